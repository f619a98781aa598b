"""Theorem 3 (section 4.1) on generated zig-zags, exactly: what holds, and what the
paper states that a search refutes (docs/theorem3.md)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from catmdp.laws import find_counterexample, violates
from catmdp.theorem3 import THEOREM3_LAWS

TRUE_LAWS = [law for law in THEOREM3_LAWS if not law.expected_false]
FALSE_LAWS = [law for law in THEOREM3_LAWS if law.expected_false]


@pytest.mark.parametrize("law", TRUE_LAWS, ids=lambda law: law.name)
@settings(max_examples=150)
@given(data=st.data())
def test_law(law, data):
    law.check(data.draw(law.strategy))


@pytest.mark.slow
@pytest.mark.parametrize("law", FALSE_LAWS, ids=lambda law: law.name)
def test_paper_statement_is_refuted_by_search(law):
    """A random search finds a counterexample (slow: 1-2 minutes each; the smallest
    counterexample is a fast test in tests/test_errata.py)."""
    x = find_counterexample(law)
    assert x is not None and violates(law, x)
