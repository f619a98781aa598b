"""Subprocesses (the paper's Definition "Subprocess of MDP" and its proposition).

A subprocess is an injective morphism N -> M; it is full when the psi square is
cartesian (every action of M at a state of N comes from N).  For S1 in S the
canonical subprocess has actions A1 = psi^-1(S1) cap T^-1(f_* P_S1): the actions
at S1 whose distributions are supported in S1.  It is the maximal subprocess on
S1: any subprocess with states S1 factors uniquely through it (``factor``).
"""

from __future__ import annotations

import numpy as np

from .errors import FactorizationError, MDPValidationError, ZigZagError
from .mdp import MDP, _row_ids
from .morphism import Morphism


def _state_indices(M: MDP, states) -> np.ndarray:
    """Sorted state indices from a boolean mask, integer indices, or a list of labels
    (any non-integer element makes the list a list of labels, so tuple labels work)."""
    if isinstance(states, (list, tuple)) and any(
            not isinstance(x, (int, np.integer)) or isinstance(x, bool) for x in states):
        if M.state_labels is None:
            raise MDPValidationError("states given by label, but the MDP has no state labels")
        index = {lab: i for i, lab in enumerate(M.state_labels)}
        missing = [x for x in states if x not in index]
        if missing:
            raise MDPValidationError(f"unknown state label {missing[0]!r}")
        return np.unique(np.array([index[x] for x in states], dtype=np.int64))
    arr = np.asarray(states)
    if arr.dtype == bool:
        if arr.shape != (M.n_states,):
            raise MDPValidationError(f"state mask has shape {arr.shape}, expected ({M.n_states},)")
        return np.flatnonzero(arr)
    if arr.size and arr.dtype.kind not in "iu":
        raise MDPValidationError(f"states must be a mask, indices or labels, got dtype {arr.dtype}")
    arr = arr.astype(np.int64).ravel()
    bad = np.flatnonzero((arr < 0) | (arr >= M.n_states))
    if len(bad):
        raise MDPValidationError(f"state {arr[bad[0]]} is out of range (n_states = {M.n_states})")
    return np.unique(arr)


def closed_actions(M: MDP, mask: np.ndarray) -> np.ndarray:
    """Boolean mask of A1 = psi^-1(S1) cap T^-1(P_S1) for a state mask S1 (O(nnz))."""
    outside = np.bincount(_row_ids(M.T.indptr), weights=~mask[M.T.indices], minlength=M.n_actions)
    return mask[M.psi] & (outside == 0)


def subprocess(M: MDP, states) -> Morphism:
    """The canonical maximal subprocess N -> M on a state subset (indices, mask or labels).

    N's states are the chosen states in increasing order; its actions are those of M
    at these states whose successors all lie among them, in increasing order.
    """
    idx = _state_indices(M, states)
    mask = np.zeros(M.n_states, dtype=bool)
    mask[idx] = True
    acts = np.flatnonzero(closed_actions(M, mask))
    return Morphism(M.restrict(idx, acts), M, idx, acts)


def _inverse(x: np.ndarray, n: int) -> np.ndarray:
    inv = np.full(n, -1, dtype=np.int64)
    inv[x] = np.arange(len(x), dtype=np.int64)
    return inv


def factor(m: Morphism, n: Morphism) -> Morphism:
    """The unique h with n . h = m, for a subprocess (injective) n and m with the same target.

    Raises ``FactorizationError`` naming the first state or action of m's source whose
    image is not in n's image (the paper's proposition: a subprocess on the same states
    always factors through the canonical one).
    """
    if not n.is_injective():
        raise FactorizationError("factor needs an injective n (a subprocess) to factor through")
    if m.target is not n.target and not m.target.same_as(n.target, atol=0.0):
        raise FactorizationError("m and n must have the same target")
    hf = _inverse(n.f, n.target.n_states)[m.f]
    hg = _inverse(n.g, n.target.n_actions)[m.g]
    src = m.source
    if np.any(hf < 0):
        s = int(np.flatnonzero(hf < 0)[0])
        raise FactorizationError(f"{src.state_name(s)} maps to target state {int(m.f[s])}, "
                                 f"which is not in the image of the subprocess")
    if np.any(hg < 0):
        a = int(np.flatnonzero(hg < 0)[0])
        raise FactorizationError(f"{src.action_name(a)} maps to target action {int(m.g[a])}, "
                                 f"which is not in the image of the subprocess")
    return Morphism(src, n.source, hf, hg)


def inclusion(M: MDP, keep_actions: np.ndarray) -> Morphism:
    """The subprocess M' -> M that keeps all states and the actions in the boolean mask."""
    acts = np.flatnonzero(keep_actions)
    return Morphism(M.restrict(np.arange(M.n_states), acts), M, np.arange(M.n_states), acts)


def puncture(M: MDP, n: Morphism) -> tuple[Morphism, Morphism]:
    """Make the subprocess n: N -> M full (the paper's remark on forward-moving zig-zags).

    Removes from M every action at a state of N that does not come from N: for the
    canonical subprocess these are exactly the actions that can leave N.  Returns
    ``(n_full, incl)``: n_full: N -> M' is a full subprocess and incl: M' -> M the
    inclusion, with incl . n_full = n.
    """
    if n.target is not M and not n.target.same_as(M, atol=0.0):
        raise ZigZagError("puncture(M, n) needs a subprocess n whose target is M")
    if not n.is_injective():
        raise ZigZagError("puncture needs a subprocess (injective morphism)")
    at_N = np.zeros(M.n_states, dtype=bool)
    at_N[n.f] = True
    from_N = np.zeros(M.n_actions, dtype=bool)
    from_N[n.g] = True
    incl = inclusion(M, ~at_N[M.psi] | from_N)
    return factor(n, incl), incl
