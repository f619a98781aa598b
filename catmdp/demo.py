"""The worked example behind ``catmdp demo``: the paper's Lift task as a small zig-zag.

reach <- reached -> lift, exact: the hand walks towards the object along a line of
cells (an attempt succeeds with probability 3/4); `reached` is the cell at the
object (no actions of its own, so the zig-zag is forward-moving); lift then raises
the object (a grip succeeds with probability 2/3).  Rewards are the paper's shaped
rewards, in expectation per action: distance decrease for reach, height gain for lift.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from .colimit import pushout
from .mdp import MDP
from .morphism import Morphism, identity
from .subprocess import subprocess
from .theorem3 import check_theorem3
from .zigzag import ZigZag

GAMMA = Fraction(9, 10)


def reach_mdp(n: int = 4) -> MDP:
    """Distance cells d = n-1 .. 0 to the object; 'toward' moves one cell closer with
    probability 3/4 (expected reward 3/4), 'away' one cell back (reward -1)."""
    states = [f"d{d}" for d in range(n - 1, -1, -1)]
    acts: dict[str, dict] = {}
    for d in range(n - 1, 0, -1):
        acts[f"toward@d{d}"] = {"state": f"d{d}", "T": {f"d{d - 1}": "3/4", f"d{d}": "1/4"}, "R": "3/4"}
        if d < n - 1:
            acts[f"away@d{d}"] = {"state": f"d{d}", "T": {f"d{d + 1}": 1}, "R": -1}
    return MDP.from_dict({"states": states, "actions": acts})


def lift_mdp() -> MDP:
    """At the object ('d0'): 'grip' closes with probability 2/3; from 'held', 'raise' lifts
    it 1 unit (reward 1) to 'up', where 'hold' keeps it (reward 0)."""
    return MDP.from_dict({"states": ["d0", "held", "up"], "actions": {
        "grip": {"state": "d0", "T": {"held": "2/3", "d0": "1/3"}, "R": 0},
        "raise": {"state": "held", "T": {"up": 1}, "R": 1},
        "drop": {"state": "held", "T": {"d0": 1}, "R": 0},
        "hold": {"state": "up", "T": {"up": 1}, "R": 0},
    }})


def lift_zigzag() -> ZigZag:
    """reach <- reached -> lift, glued at the object cell d0."""
    reach, lift = reach_mdp(), lift_mdp()
    reached = subprocess(reach, ["d0"])  # N_r: distance below one cell; no actions
    into_lift = Morphism(reached.source, lift, np.array([0]), np.zeros(0, dtype=np.int64))
    return ZigZag([reach, lift], [(reached, into_lift)])


def _show(M: MDP, indent: str = "    ") -> str:
    lines = []
    names = M.state_labels or range(M.n_states)
    for s in range(M.n_states):
        acts = M.actions_at(s)
        if not len(acts):
            lines.append(f"{indent}{names[s]}: (no actions)")
        for a in acts:
            lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
            dist = ", ".join(f"{names[c]}: {Fraction(int(x), int(M.T_den[a]))}"
                             for c, x in zip(M.T.indices[lo:hi], M.T_num[lo:hi]))
            lab = M.action_labels[a] if M.action_labels else a
            lines.append(f"{indent}{names[s]} --{lab}, R={M.R_exact[a]}--> {{{dist}}}")
    return "\n".join(lines)


def run(out=print) -> bool:
    """Print the worked example; return True when every check passed."""
    Z = lift_zigzag()
    reach, lift = Z.components
    reached, into_lift = Z.interfaces[0]
    out("catmdp demo: the Lift task as a zig-zag  reach <- reached -> lift  (exact arithmetic)\n")
    out(f"M_reach {reach!r}\n{_show(reach)}")
    out(f"M_lift {lift!r}\n{_show(lift)}")
    out(f"N_reached = canonical subprocess of M_reach on {{d0}}: {reached.source!r}")
    ok = True
    for name, m in (("N_reached -> M_reach", reached), ("N_reached -> M_lift", into_lift)):
        m.check()
        out(f"  {name}: morphism check passed; kind = {m.kind()}")
    po = pushout(reached, into_lift)
    C = po.apex
    a, b = po.legs
    out(f"\nPushout M_reach  U_N  M_lift = {C!r}\n{_show(C)}")
    out(f"  leg M_reach -> C: f = {a.f.tolist()}, g = {a.g.tolist()}  ({a.kind()})")
    out(f"  leg M_lift  -> C: f = {b.f.tolist()}, g = {b.g.tolist()}  ({b.kind()})")
    a.check(), b.check()
    square = (a @ reached).same_maps(b @ into_lift)
    w = po.universal(a, b)
    out(f"  square commutes: {square}; universal map for the cocone (legs) is the identity: "
        f"{w.same_maps(identity(C))}")
    ok &= square and w.same_maps(identity(C))
    iso = Z.canonical_iso()
    out(f"  ZigZag.composite() vs iterated pushouts: isomorphic, f = {iso.f.tolist()}")
    out(f"  forward-moving: {Z.is_forward_moving()}")
    report = check_theorem3(Z, GAMMA)
    out(f"\n{report}")
    names = C.state_labels or tuple(range(C.n_states))
    vals = ", ".join(f"{names[s]}: {report.v_star[s]}" for s in range(C.n_states))
    out(f"  v* on the composite: {vals}")
    ok &= bool(report.optimal)
    out("\nThe paper's Theorem 3 as stated (forward-moving + literal monotonicity) is not enough:")
    from .theorem3 import counterexample
    bad = check_theorem3(counterexample(), Fraction(1, 2))
    out(f"{bad}\n(see docs/theorem3.md)")
    ok &= bad.forward_moving and bad.monotone_literal and not bad.optimal
    out(f"\ndemo {'passed' if ok else 'FAILED'}")
    return bool(ok)
