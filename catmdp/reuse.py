"""Reuse and recycle: component policies across zig-zag composites, warm starts.

Reuse (the paper's section 4: reach and lift, learned for Lift, reused in Stack and
Pick-and-place).  A policy computed on a component M_i of one zig-zag is a policy on the
same component of any other zig-zag; ``reuse`` transports the known component policies
along the legs M_i -> C_n into the new composite, solves only the remaining components,
and stitches (``theorem3.stitched_policy``).  The stitched policy is optimal on C_n when
Theorem 3's hypotheses hold (check with ``theorem3.check_theorem3(zz, gamma,
policies=result.component_policies)``).  Accounting counts Bellman backups
(``SolveResult.backups``, one per action per sweep): done now, versus solving every
component from scratch.

Recycle.  The solvers take warm starts (values or a policy); ``recycle`` solves a
perturbed model from the values of the unperturbed one (e.g. lift-a-can from
lift-a-block).  Value iteration converges from any start, so the warm answer equals the
cold one within the solvers' guaranteed bounds (exactly, with exact policy iteration).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .errors import SolverError
from .mdp import MDP
from .morphism import Morphism
from .theorem3 import stitched_policy
from .zigzag import ZigZag


def _default_solver(exact: bool) -> Callable:
    from .solve import policy_iteration  # (``catmdp.solve`` the attribute is the function)

    if exact:
        return lambda M, gamma: policy_iteration(M, gamma, exact=True)
    return lambda M, gamma: policy_iteration(M, gamma)


def transport_policy(iso: Morphism, policy) -> np.ndarray:
    """A policy on iso.source carried to iso.target along an isomorphism (bijective f, g)."""
    if not iso.is_injective() or not iso.is_surjective():
        raise SolverError("transport_policy needs an isomorphism (bijective on states and actions)")
    policy = np.asarray(policy, dtype=np.int64)
    out = np.full(iso.target.n_states, -1, dtype=np.int64)
    has = policy >= 0
    out[iso.f[has]] = iso.g[policy[has]]
    return out


def _check_component_policy(M: MDP, policy, i: int) -> np.ndarray:
    pol = np.asarray(policy, dtype=np.int64)
    if pol.shape != (M.n_states,):
        raise SolverError(f"known policy for component {i}: expected {M.n_states} entries, got shape {pol.shape}")
    has = M.action_counts > 0
    bad = np.flatnonzero(has & ((pol < 0) | (pol >= M.n_actions)))
    if len(bad) == 0:
        acting = np.flatnonzero(has)
        wrong = acting[M.psi[pol[acting]] != acting]
        bad = wrong
    if len(bad):
        raise SolverError(f"known policy for component {i}: no valid action at {M.state_name(int(bad[0]))}")
    return np.where(has, pol, -1)


@dataclass(frozen=True, eq=False)
class ReuseResult:
    """What ``reuse`` did.

    ``policy``: the stitched policy on the composite (``owner[s]`` the component followed);
    ``component_policies``: pi_i per component; ``solved``: {i: SolveResult} for the
    components solved now; ``reused``: indices taken from ``known``; ``backups_done``: sum
    of backups of the solves done now; ``backups_scratch``: the same for solving every
    component (reused ones at their recorded cost; None if a cost is unknown);
    ``backups_saved`` = scratch - done.
    """

    policy: np.ndarray
    owner: np.ndarray
    component_policies: list
    solved: dict
    reused: list
    backups_done: int
    backups_scratch: int | None
    backups_saved: int | None
    scratch_costs: dict = field(default_factory=dict)

    def __str__(self) -> str:
        return (f"reused components {self.reused}, solved {sorted(self.solved)}; backups done "
                f"{self.backups_done}, from scratch {self.backups_scratch}, saved {self.backups_saved}")


def reuse(zigzag: ZigZag, known: Mapping, gamma, *, exact: bool = False,
          solver: Callable | None = None, measure_scratch: bool = False) -> ReuseResult:
    """Stitched policy on ``zigzag``'s composite, reusing known component policies.

    ``known[i]``: for component M_i, a ``SolveResult`` (its policy and its cost in backups
    are used), a policy array on M_i, or a pair ``(policy, iso)`` with ``iso: M' -> M_i``
    an isomorphism from the MDP the policy was computed on.  Every other component is
    solved with ``solver(M, gamma)`` (default: policy iteration, exact if ``exact``).
    Reused policies are transported along the composite's legs by ``stitched_policy``.
    ``measure_scratch=True`` solves reused components given without a recorded cost, only
    to report what solving them from scratch would have cost.
    """
    solver = solver or _default_solver(exact)
    comps = zigzag.components
    for i in known:
        if not 0 <= int(i) < len(comps):
            raise SolverError(f"known policy for component {i}: the zig-zag has components 0..{len(comps) - 1}")
    pis, solved, reused, scratch = [], {}, [], {}
    for i, M in enumerate(comps):
        if i in known:
            k = known[i]
            cost = None
            if hasattr(k, "policy") and hasattr(k, "backups"):
                pol, cost = k.policy, int(k.backups)
            elif isinstance(k, tuple) and len(k) == 2 and isinstance(k[1], Morphism):
                pol = transport_policy(k[1], k[0])
            else:
                pol = k
            pis.append(_check_component_policy(M, pol, i))
            reused.append(i)
            if cost is None and measure_scratch:
                cost = int(solver(M, gamma).backups)
            scratch[i] = cost
        else:
            res = solver(M, gamma)
            solved[i] = res
            pis.append(np.asarray(res.policy, dtype=np.int64))
            scratch[i] = int(res.backups)
    policy, owner = stitched_policy(zigzag, pis)
    done = sum(int(r.backups) for r in solved.values())
    total = None if any(v is None for v in scratch.values()) else sum(int(v or 0) for v in scratch.values())
    return ReuseResult(policy, owner, pis, solved, reused, done, total,
                       None if total is None else total - done, scratch)


def recycle(M: MDP, previous, gamma, method: str = "vi", **kw):
    """Solve M warm-started from a previous solution (a ``SolveResult`` or state values) of a
    related model with the same states, e.g. a perturbed T or R.  ``method``: "vi" (value
    iteration from the values), "pi" (policy iteration from their greedy policy), or
    "exact" (exact policy iteration from the previous policy)."""
    from .solve import policy_iteration, value_iteration

    values = getattr(previous, "values", previous)
    if method == "vi":
        return value_iteration(M, gamma, warm_start=np.asarray(values, dtype=np.float64), **kw)
    if method == "pi":
        return policy_iteration(M, gamma, warm_start=np.asarray(values, dtype=np.float64), **kw)
    if method == "exact":
        pol = getattr(previous, "policy", None)
        return policy_iteration(M, gamma, exact=True, warm_start=pol if pol is not None else values)
    raise SolverError(f"unknown method {method!r} (vi, pi, exact)")


# ------------------------------------------------------------ worked example


def _grid_reach(n: int = 3, p: str = "3/4") -> MDP:
    """n x n gripper positions, block at the far corner; 4 slippery moves (reward 0);
    at the block only "wait" (reward 1): the reached state."""
    states = [(r, c) for r in range(n) for c in range(n)]
    goal = (n - 1, n - 1)
    acts = {}
    for (r, c) in states:
        if (r, c) == goal:
            acts[f"wait@{r},{c}"] = {"state": (r, c), "T": {goal: 1}, "R": 1}
            continue
        for name, (dr, dc) in (("N", (-1, 0)), ("E", (0, 1)), ("S", (1, 0)), ("W", (0, -1))):
            t = (min(max(r + dr, 0), n - 1), min(max(c + dc, 0), n - 1))
            row: dict = {t: p} if t != (r, c) else {(r, c): 1}
            if t != (r, c):
                q = 1 - Fraction(p)
                row[(r, c)] = str(q)
            acts[f"{name}@{r},{c}"] = {"state": (r, c), "T": row, "R": 0}
    return MDP.from_dict({"states": states, "actions": acts})


def _line_task(prefix: str, length: int, r_start, r_end, p: str = "3/4") -> MDP:
    """States 0..length: at 0 "wait" (reward r_start, the interface with the previous task)
    and "go"; in between "go"/"back"; at ``length`` only "wait" (reward r_end)."""
    from fractions import Fraction

    q = str(1 - Fraction(p))
    st = [f"{prefix}{h}" for h in range(length + 1)]
    acts = {f"wait@{st[0]}": {"state": st[0], "T": {st[0]: 1}, "R": r_start}}
    for h in range(length):
        acts[f"go@{st[h]}"] = {"state": st[h], "T": {st[h + 1]: p, st[h]: q}, "R": 0}
        if h > 0:
            acts[f"back@{st[h]}"] = {"state": st[h], "T": {st[h - 1]: p, st[h]: q}, "R": 0}
    acts[f"wait@{st[-1]}"] = {"state": st[-1], "T": {st[-1]: 1}, "R": r_end}
    return MDP.from_dict({"states": st, "actions": acts})


def _glue(left: MDP, left_state, right: MDP, right_state) -> tuple[Morphism, Morphism]:
    """N = the one-state subprocess of ``left`` at ``left_state`` (its "wait"), and its
    inclusion into ``right`` at ``right_state``'s "wait"."""
    from .subprocess import subprocess

    left_labels, right_labels = left.state_labels or (), right.state_labels or ()
    n_left = subprocess(left, [left_labels.index(left_state)])
    s = right_labels.index(right_state)
    names = right.action_labels or ()
    a = next(int(a) for a in right.actions_at(s) if str(names[a]).startswith("wait"))
    return n_left, Morphism(n_left.source, right, np.array([s]), np.array([a]))


def example_tasks(n: int = 3, lift_height: int = 3, place_length: int = 3):
    """The worked example: small exact grid MDPs reach, lift, place, and the zig-zags

        lift_zz  = reach <- reached -> lift
        stack_zz = reach <- reached -> lift <- raised -> place

    Rewards: waiting at the reached / raised / placed state pays 1 / 2 / 4 per step (the
    interface "wait" actions are shared by the glued components); moves pay 0 and slip
    (stay) with probability 1/4.  Returns (reach, lift, place, lift_zz, stack_zz).
    """
    reach = _grid_reach(n)
    lift = _line_task("h", lift_height, 1, 2)
    place = _line_task("p", place_length, 2, 4)
    goal = (n - 1, n - 1)
    lift_zz = ZigZag([reach, lift], [_glue(reach, goal, lift, "h0")])
    raised = (lift.state_labels or ())[-1]
    stack_zz = ZigZag([reach, lift, place], [_glue(reach, goal, lift, "h0"), _glue(lift, raised, place, "p0")])
    return reach, lift, place, lift_zz, stack_zz
