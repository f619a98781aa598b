"""The category laws of MDP (section 3), in exact arithmetic, each with a broken input.

The laws live in ``catmdp.laws`` (shared with ``catmdp verify --laws``); each is run here
on the profile's number of generated cases (500 by default, see conftest.py).
"""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from catmdp.laws import CATEGORY_LAWS, find_counterexample, violates

TRUE_LAWS = [law for law in CATEGORY_LAWS if not law.expected_false]
FALSE_LAWS = [law for law in CATEGORY_LAWS if law.expected_false]


@pytest.mark.parametrize("law", TRUE_LAWS, ids=lambda law: law.name)
@given(data=st.data())
def test_law(law, data):
    law.check(data.draw(law.strategy))


@pytest.mark.parametrize("law", FALSE_LAWS, ids=lambda law: law.name)
def test_paper_statement_is_refuted(law):
    """Statements of the paper that are false as written: a counterexample is found."""
    x = find_counterexample(law)
    assert x is not None and violates(law, x)
