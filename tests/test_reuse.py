"""Reuse (component policies across zig-zags) and recycle (warm starts); runs the doc examples."""

from __future__ import annotations

import pathlib
import re
from fractions import Fraction

import numpy as np
import pytest

import catmdp.solve as solve
from catmdp.errors import SolverError
from catmdp.morphism import identity
from catmdp.reuse import example_tasks, recycle, reuse, transport_policy
from catmdp.theorem3 import check_theorem3

G = Fraction(9, 10)
DOC = pathlib.Path(__file__).resolve().parents[1] / "docs" / "reduce_reuse_recycle.md"


@pytest.fixture(scope="module")
def tasks():
    return example_tasks()


def test_example_is_forward_moving(tasks):
    reach, lift, place, lift_zz, stack_zz = tasks
    assert lift_zz.is_forward_moving() and stack_zz.is_forward_moving()
    assert stack_zz.components[0] is reach and stack_zz.components[1] is lift


@pytest.mark.parametrize("exact", [True, False])
def test_reuse_lift_components_in_stack(tasks, exact):
    reach, lift, place, lift_zz, stack_zz = tasks
    gamma = G if exact else 0.9
    # solve the lift-like zig-zag componentwise ...
    sols = [solve.policy_iteration(M, gamma, exact=exact) for M in lift_zz.components]
    # ... and reuse reach and lift in the stack-like one: only place is solved
    r = reuse(stack_zz, {0: sols[0], 1: sols[1]}, gamma, exact=exact)
    assert r.reused == [0, 1] and sorted(r.solved) == [2]
    scratch = [solve.policy_iteration(M, gamma, exact=exact).backups for M in stack_zz.components]
    assert r.backups_scratch == sum(scratch)
    assert r.backups_done == scratch[2] and r.backups_saved == scratch[0] + scratch[1] > 0
    rep = check_theorem3(stack_zz, gamma, exact=exact, policies=r.component_policies)
    assert rep.forward_moving and rep.monotone_literal and rep.greedy_direct and rep.optimal
    assert np.array_equal(rep.policy, r.policy)
    if exact:
        assert rep.gap == 0


def test_reuse_with_plain_policies_and_isomorphisms(tasks):
    reach, lift, place, lift_zz, stack_zz = tasks
    pi_reach = solve.policy_iteration(reach, G, exact=True).policy
    r = reuse(stack_zz, {0: pi_reach, 1: (solve.policy_iteration(lift, G, exact=True).policy, identity(lift))},
              G, exact=True)
    assert r.backups_scratch is None  # costs of plain policies unknown ...
    r2 = reuse(stack_zz, {0: pi_reach}, G, exact=True, measure_scratch=True)
    assert r2.backups_saved == solve.policy_iteration(reach, G, exact=True).backups  # ... unless measured
    assert check_theorem3(stack_zz, G, policies=r.component_policies).optimal
    assert np.array_equal(transport_policy(identity(lift), [0, 1, 2, 3][: lift.n_states]), [0, 1, 2, 3][: lift.n_states])


def test_reuse_rejects_bad_policies(tasks):
    *_, stack_zz = tasks
    with pytest.raises(SolverError, match="component 0"):
        reuse(stack_zz, {0: np.zeros(3, dtype=np.int64)}, G, exact=True)
    with pytest.raises(SolverError, match="components 0..2"):
        reuse(stack_zz, {5: np.zeros(3, dtype=np.int64)}, G, exact=True)


def _perturbed(slip: str):
    from catmdp.reuse import _line_task
    return _line_task("h", 6, 1, 2, p=slip)


def test_recycle_warm_equals_cold_float():
    base = _perturbed("3/4").to_float()
    new = _perturbed("2/3").to_float()
    old = solve.value_iteration(base, 0.95, tol=1e-9)
    cold = solve.value_iteration(new, 0.95, tol=1e-9)
    warm = recycle(new, old, 0.95, tol=1e-9)
    slack = 1e-10 * (1 + np.abs(cold.values).max())  # the last sweep's round-off, as in the solve laws
    assert np.max(np.abs(cold.values - warm.values)) <= cold.bound + warm.bound + slack
    assert warm.iterations <= cold.iterations
    warm_pi = recycle(new, old, 0.95, method="pi")
    assert np.max(np.abs(warm_pi.values - cold.values)) <= warm_pi.bound + cold.bound + slack


def test_recycle_warm_equals_cold_exact():
    base, new = _perturbed("3/4"), _perturbed("2/3")
    old = solve.policy_iteration(base, G, exact=True)
    cold = solve.policy_iteration(new, G, exact=True)
    warm = recycle(new, old, G, method="exact")
    assert list(warm.values) == list(cold.values) and list(warm.policy) == list(cold.policy)


def _doc_blocks():
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def test_doc_has_examples():
    assert len(_doc_blocks()) >= 3


@pytest.mark.parametrize("i", range(3))
def test_doc_examples_run(i):
    blocks = _doc_blocks()
    if i < len(blocks):
        exec(compile(blocks[i], f"{DOC.name}[{i}]", "exec"), {"__name__": "__doc_example__"})
