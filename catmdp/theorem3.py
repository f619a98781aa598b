"""Theorem 3 (section 4.1): stitched component policies on a zig-zag composite.

The paper: if the zig-zag is forward-moving and v* of C_n is monotonic, following the
individually computed policies pi_i on each M_i is optimal on C_n.  ``check_theorem3``
computes, exactly on exact MDPs:
  (1) forward-moving, and which N_i -> M_i is not full;
  (2) the paper's monotonicity, literally: at each state of M_i the argmax sets of
      sum_{s' in S_i} T(a)(s') (R_i(a) + gamma v*_{C_n}(s')) and of the same with
      v*_{C_[i,n]} coincide;
  (3) the direct condition: each pi_i is greedy for v*_{C_n} where it is followed;
  (4) the value of the stitched policy against v*_{C_n}: the gap and where it is largest.
It also reports ``monotone_local``: every M_i-optimal action is C_n-optimal where pi_i is
followed, which is sufficient whatever the tie-breaking.  For gamma < 1, (3) holds iff
the gap is 0.  docs/theorem3.md gives the smallest counterexample to the literal theorem.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from .errors import SolverError
from .solve import optimal_actions
from .zigzag import ZigZag

DEFAULT_TOL = 1e-9
"""Float mode: values and action values within this absolute tolerance count as equal."""


def _solver(exact: bool):
    from . import solve
    if exact:
        from . import exact_solve

        def opt(M, gamma):
            return exact_solve.policy_iteration_exact(M, gamma)

        return opt, exact_solve.evaluate_exact
    return (lambda M, gamma: solve.policy_iteration(M, gamma)), solve.evaluate


def stitched_policy(zigzag: ZigZag, policies) -> tuple[np.ndarray, np.ndarray]:
    """The stitched policy on C_n and the component followed at each state.

    At a state of C_n follow pi_i of the latest component M_i whose image contains it
    (an agent that reaches N_i switches to pi_{i+1}); where pi_i has no action there
    (-1) the latest earlier component with one is followed.  Returns (policy on C_n,
    owner index per state; -1 where no component acts).
    """
    C = zigzag.composite()
    n_states = C.apex.n_states
    policy = np.full(n_states, -1, dtype=np.int64)
    owner = np.full(n_states, -1, dtype=np.int64)
    for i, (leg, pi) in enumerate(zip(C.legs, policies)):
        pi = np.asarray(pi, dtype=np.int64)
        acts = pi >= 0
        policy[leg.f[acts]] = leg.g[pi[acts]]
        owner[leg.f[acts]] = i
    return policy, owner


def _fmt_value(x) -> str:
    """An exact value in full, or (past 1,000 digits, where Python refuses to print long
    integers) its float value and the size of its exact denominator."""
    if isinstance(x, Fraction) and max(x.numerator.bit_length(), x.denominator.bit_length()) > 3000:
        return f"{float(x):.15g} (exact rational, {x.denominator.bit_length()}-bit denominator)"
    return str(x)


@dataclass(frozen=True, eq=False)
class Theorem3Report:
    """What ``check_theorem3`` found; ``str(report)`` is a readable summary."""

    exact: bool
    gamma: object
    forward_moving: bool
    not_full: list
    monotone_literal: bool
    monotone_literal_failures: list  # (component i, state of M_i)
    monotone_local: bool
    monotone_local_failures: list  # (component i, state of M_i)
    greedy_direct: bool
    greedy_failures: list  # states of C_n where the stitched action is not C_n-optimal
    gap: object
    gap_state: int
    optimal: bool
    v_star: np.ndarray = field(repr=False)
    v_stitched: np.ndarray = field(repr=False)
    policy: np.ndarray = field(repr=False)
    owner: np.ndarray = field(repr=False)

    def __str__(self) -> str:
        def mark(b):
            return "yes" if b else "NO"

        lines = [
            f"Theorem 3 check ({'exact' if self.exact else 'float'}, gamma = {self.gamma})",
            f"  (1) forward-moving:          {mark(self.forward_moving)}"
            + (f"  (not full: N_{self.not_full})" if self.not_full else ""),
            f"  (2) monotone (paper, literal): {mark(self.monotone_literal)}"
            + (f"  (fails at {self.monotone_literal_failures[:5]})" if self.monotone_literal_failures else ""),
            f"      monotone (local => global): {mark(self.monotone_local)}"
            + (f"  (fails at {self.monotone_local_failures[:5]})" if self.monotone_local_failures else ""),
            f"  (3) each pi_i greedy for v*_Cn: {mark(self.greedy_direct)}"
            + (f"  (fails at composite states {self.greedy_failures[:5]})" if self.greedy_failures else ""),
            f"  (4) gap max(v* - v_stitched) = {_fmt_value(self.gap)}"
            + (f" at composite state {self.gap_state}" if not self.optimal else ""),
            f"  stitched policy optimal:     {mark(self.optimal)}",
        ]
        return "\n".join(lines)


def check_theorem3(zigzag: ZigZag, gamma, exact: bool = True, tol: float = DEFAULT_TOL,
                   policies=None) -> Theorem3Report:
    """Check Theorem 3's hypotheses and conclusion on a zig-zag (see the module docstring).

    ``exact=True`` needs exact MDPs and a rational gamma; all comparisons are then exact.
    Float mode compares with the absolute tolerance ``tol``.  ``policies`` overrides the
    component policies pi_i (default: the optimal policy of each M_i alone, lowest-index
    ties).
    """
    if exact:
        if not all(M.is_exact for M in zigzag.components):
            raise SolverError("exact=True needs exact component MDPs (use MDP.to_exact())")
        gamma = Fraction(gamma) if not isinstance(gamma, str) else Fraction(gamma)
        tol = 0
    optimize, evaluate = _solver(exact)
    comp = zigzag.composite()
    C = comp.apex
    if exact:
        # exact mode needs v*, the policies and the exact argmax sets, not the Q fractions:
        # skip building them (at 10,000 states they cost minutes and gigabytes)
        from . import exact_solve as es
        sols: list = [es._optimal_no_q(M, gamma) for M in zigzag.components]
        star: Any = es._optimal_no_q(C, gamma)
        opt_C = star.opt_mask  # == optimal_actions(C, Q*, 0): Q*(a) == v*(psi a)
    else:
        sols = [optimize(M, gamma) for M in zigzag.components]
        star = optimize(C, gamma)
        opt_C = optimal_actions(C, star.Q, tol)
    v_star = star.values
    pis = [s.policy for s in sols] if policies is None else [np.asarray(p) for p in policies]
    policy, owner = stitched_policy(zigzag, pis)
    if exact and np.array_equal(policy, star.policy):
        v_st = v_star  # the same policy: its exact value is v*, no second solve
    elif exact:
        v_st = es._evaluate_values(C, policy, gamma)
    else:
        v_st = evaluate(C, policy, gamma).values

    # (3) direct condition, and the local-monotone condition, where pi_i is followed
    acting = np.flatnonzero(policy >= 0)
    greedy_fail = acting[~opt_C[policy[acting]]]
    local_fail = []
    lit_fail = []
    for i, (M, leg, sol) in enumerate(zip(zigzag.components, comp.legs, sols)):
        followed = owner[leg.f] == i
        loc = sol.opt_mask if exact else optimal_actions(M, sol.Q, tol)
        bad = loc & ~opt_C[leg.g] & followed[M.psi]
        local_fail += [(i, int(s)) for s in np.unique(M.psi[bad])]
        # (2) the literal condition: argmax sets with v*_{C_n} and with v*_{C_[i,n]}
        if exact and i == 0:
            # C_[0,n] is C_n (truncate(0) is the same diagram): q_trunc = q_full
            diff = np.zeros(M.n_actions, dtype=bool)
        elif exact:
            trunc = zigzag.truncate(i).composite()
            v_trunc = _iso_values(trunc.legs[0], sol) if len(trunc.legs) == 1 else None
            if v_trunc is None:
                v_trunc = es._optimal_no_q(trunc.apex, gamma).values
            # the argmax sets of _component_q, from integers (no reduced Fractions)
            diff = (es._exact_q_argmax(M, v_star[leg.f], gamma)
                    != es._exact_q_argmax(M, v_trunc[trunc.legs[0].f], gamma))
        else:
            q_full = _component_q(M, leg.f, v_star, gamma)
            trunc = zigzag.truncate(i).composite()
            v_trunc = optimize(trunc.apex, gamma).values
            q_trunc = _component_q(M, trunc.legs[0].f, v_trunc, gamma)
            diff = optimal_actions(M, q_full, tol) != optimal_actions(M, q_trunc, tol)
        lit_fail += [(i, int(s)) for s in np.unique(M.psi[diff])]
    if exact:
        from .exact_solve import _max_gap
        gap, k = _max_gap(v_star, v_st)
    else:
        d = v_star - v_st
        k = int(np.argmax(d)) if len(d) else -1
        gap = d[k] if len(d) else 0.0
    optimal = bool(gap <= tol)
    return Theorem3Report(
        exact=exact, gamma=gamma, forward_moving=zigzag.is_forward_moving(), not_full=zigzag.not_full(),
        monotone_literal=not lit_fail, monotone_literal_failures=lit_fail,
        monotone_local=not local_fail, monotone_local_failures=local_fail,
        greedy_direct=len(greedy_fail) == 0, greedy_failures=[int(s) for s in greedy_fail],
        gap=gap, gap_state=k, optimal=optimal, v_star=v_star, v_stitched=v_st, policy=policy, owner=owner)


def _component_q(M, f, v, gamma) -> np.ndarray:
    """sum_{s' in S_i} T_i(a)(s') (R_i(a) + gamma v(f(s'))) for every action of M_i."""
    vf = v[f]
    if M.is_exact and vf.dtype == object:
        from .exact_solve import _exact_q
        # integer arithmetic on a common denominator, reduced Fractions out
        return _exact_q(M, vf, gamma)
    return M.R + gamma * (M.T @ vf.astype(np.float64))


def _iso_values(leg, sol):
    """v* of the apex of a one-component composite M_i -> C_[i,i], from v* of M_i, when
    the leg is an isomorphism (bijective on states and actions; optimal values are
    invariant under isomorphisms); else None."""
    M, C = leg.source, leg.target
    if (M.n_states != C.n_states or M.n_actions != C.n_actions
            or len(np.unique(leg.f)) != C.n_states or len(np.unique(leg.g)) != C.n_actions):
        return None
    v = np.empty(C.n_states, dtype=object)
    v[leg.f] = sol.values
    return v


# ------------------------------------------------------------------ laws


def counterexample() -> ZigZag:
    """The smallest counterexample to Theorem 3 as stated (docs/theorem3.md):
    M0: s --stay, R=1--> s, s --go, R=0--> g; N0 = {g} with no actions; M1: g --win, R=10--> g.
    Forward-moving and literally monotone; at gamma = 1/2 the stitched policy loses 8."""
    from .mdp import MDP
    from .morphism import Morphism
    from .subprocess import subprocess

    M0 = MDP.from_dict({"states": ["s", "g"], "actions": {
        "stay": {"state": "s", "T": {"s": 1}, "R": 1},
        "go": {"state": "s", "T": {"g": 1}, "R": 0}}})
    M1 = MDP.from_dict({"states": ["g"], "actions": {"win": {"state": "g", "T": {"g": 1}, "R": 10}}})
    n0 = subprocess(M0, ["g"])
    return ZigZag([M0, M1], [(n0, Morphism(n0.source, M1, np.array([0]), np.zeros(0, dtype=np.int64)))])


GAMMA = Fraction(9, 10)
"""Discount used by the Theorem 3 laws (exact)."""


def brute_force_values(M, gamma) -> np.ndarray:
    """v* by exact evaluation of every deterministic policy (tiny MDPs only): the
    optimal value is the statewise maximum over all policies."""
    import itertools

    from .exact_solve import evaluate_exact

    choices = [M.actions_at(s).tolist() or [-1] for s in range(M.n_states)]
    best = np.zeros(0, dtype=object)
    for k, pol in enumerate(itertools.product(*choices)):
        v = evaluate_exact(M, np.asarray(pol, dtype=np.int64), gamma).values
        best = v if k == 0 else np.maximum(best, v)
    return best


def _n_policies(M) -> int:
    return int(np.prod(np.maximum(M.action_counts, 1), dtype=object)) if M.n_states else 1


def _law_direct(Z):
    r = check_theorem3(Z, GAMMA)
    if r.greedy_direct != r.optimal:
        raise AssertionError(f"greedy_direct = {r.greedy_direct} but optimal = {r.optimal} (gap {r.gap})")


def _law_local(Z):
    r = check_theorem3(Z, GAMMA)
    if r.monotone_local and not r.optimal:
        raise AssertionError(f"monotone (local => global) holds but the gap is {r.gap}")


def _law_vacuous(Z):
    r = check_theorem3(Z, GAMMA)
    if r.forward_moving and not r.monotone_literal:
        raise AssertionError(f"forward-moving but the literal monotonicity fails at "
                             f"{r.monotone_literal_failures}")


def _law_brute(Z):
    C = Z.composite().apex
    if _n_policies(C) > 512:
        return
    r = check_theorem3(Z, GAMMA)
    vb = brute_force_values(C, GAMMA)
    if not np.all(vb == r.v_star):
        raise AssertionError(f"solver v* {r.v_star.tolist()} != brute force {vb.tolist()}")
    if r.optimal != bool(np.all(r.v_stitched == vb)):
        raise AssertionError("the checker's verdict differs from brute force")


def _law_paper(Z):
    r = check_theorem3(Z, GAMMA)
    if r.forward_moving and r.monotone_literal and not r.optimal:
        raise AssertionError(f"forward-moving and monotone (literal), yet the gap is {r.gap} at "
                             f"composite state {r.gap_state}")


def _law_no_forward(Z):
    r = check_theorem3(Z, GAMMA)
    if r.monotone_literal and not r.optimal:
        raise AssertionError(f"monotone (literal) without forward-moving: gap {r.gap}")


def _law_no_monotone(Z):
    r = check_theorem3(Z, GAMMA)
    if r.forward_moving and not r.optimal:
        raise AssertionError(f"forward-moving without monotonicity: gap {r.gap}")


def _theorem3_laws():
    from . import strategies as cs
    from .laws import Law

    fm = cs.zigzags(forward_moving=True)
    anyz = cs.zigzags()
    return [
        Law("Theorem 3: direct condition iff optimal", "each pi_i greedy for v*_Cn <=> gap 0",
            anyz, _law_direct),
        Law("Theorem 3, corrected", "local => global monotonicity implies the stitched policy is "
            "optimal", anyz, _law_local),
        Law("Theorem 3: checker = brute force", "v* and the verdict agree with enumeration of all "
            "policies", anyz, _law_brute),
        Law("literal monotonicity is vacuous", "forward-moving implies the paper's monotonicity",
            fm, _law_vacuous),
        Law("paper: Theorem 3 as stated", "forward-moving + monotone (literal) => optimal",
            fm, _law_paper, expected_false=True),
        Law("paper: Theorem 3 without forward-moving", "monotone (literal) => optimal",
            anyz, _law_no_forward, expected_false=True),
        Law("paper: Theorem 3 without monotonicity", "forward-moving => optimal",
            fm, _law_no_monotone, expected_false=True),
    ]


def __getattr__(name):
    if name == "THEOREM3_LAWS":
        return _theorem3_laws()
    raise AttributeError(name)
