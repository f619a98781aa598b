"""Import and export of MDPs: gymnasium, pymdptoolbox, PRISM/Storm explicit, networkx, native .npz.

Every converter states how it maps the other format onto the paper's (S, A, psi, T, R)
with per-action rewards R: A -> R.  Optional packages (gymnasium, pymdptoolbox,
stormpy) are never imported here: the converters work on their plain data.

Index conventions
-----------------
* ``from_gymnasium`` and ``from_pymdptoolbox`` number the actions of A state-major:
  action ``s * n_a + a`` is gymnasium/pymdptoolbox action ``a`` at state ``s``.
* "The k-th action of state s" (``to_pymdptoolbox``, PRISM choice ``k``) is
  ``M.actions_at(s)[k]``, i.e. the actions of s in increasing index order.

Errors: malformed input raises ``MDPValidationError``; missing, corrupt or truncated
files raise ``FileFormatError`` (never a raw numpy, zip or parse error).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from fractions import Fraction
from io import BytesIO
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import scipy.sparse as sp

from . import exact as ex
from .errors import CatMDPError, FileFormatError, MDPValidationError
from .mdp import MDP, _exact_mdp
from .morphism import Morphism

__all__ = [
    "FORMAT_VERSION", "TERMINAL_LABEL", "diagram_to_networkx", "from_gymnasium", "from_networkx",
    "from_pymdptoolbox", "load", "prism_labels", "read_prism", "save", "to_gymnasium_P",
    "to_networkx", "to_pymdptoolbox", "write_prism",
]

TERMINAL_LABEL = "terminal"
"""Label of the absorbing sink added by ``from_gymnasium`` and of the action-less states
written by ``write_prism`` (Storm needs a choice at every state)."""

# ============================================================== gymnasium

GYM_ACTION_NAMES = {
    "FrozenLakeEnv": ("LEFT", "DOWN", "RIGHT", "UP"),
    "CliffWalkingEnv": ("UP", "RIGHT", "DOWN", "LEFT"),
    "TaxiEnv": ("SOUTH", "NORTH", "EAST", "WEST", "PICKUP", "DROPOFF"),
}
"""Action names of gymnasium's toy-text environments (from their documentation)."""


def _gym_state_labels(env, n_s: int) -> tuple:
    u = getattr(env, "unwrapped", env)
    name = type(u).__name__
    if name == "TaxiEnv" and hasattr(u, "decode"):
        return tuple(tuple(int(x) for x in u.decode(s)) for s in range(n_s))
    shape = None
    if getattr(u, "desc", None) is not None:
        shape = np.asarray(u.desc).shape
    elif getattr(u, "shape", None) is not None:
        shape = tuple(u.shape)
    if shape is not None and len(shape) == 2 and shape[0] * shape[1] == n_s:
        return tuple((s // shape[1], s % shape[1]) for s in range(n_s))
    return tuple(range(n_s))


def from_gymnasium(env, *, state_labels: Sequence | None = None,
                   action_names: Sequence | None = None, max_denominator: int | None = None) -> MDP:
    """The MDP of a gymnasium toy-text environment's transition table ``env.unwrapped.P``.

    ``env`` may be an environment (FrozenLake, Taxi, CliffWalking, any env with a ``P``
    table) or the table itself: ``P[s][a] = [(prob, next_state, reward, terminated), ...]``.

    * States 0..n_s-1 are gymnasium's; state ``n_s`` is an absorbing sink with **no
      actions**, labelled ``TERMINAL_LABEL``.  A transition with ``terminated=True`` goes
      to the sink instead of ``next_state`` (the episode ends there, so nothing is
      collected afterwards): catmdp values (terminal value 0) then equal gymnasium's
      ``V(s) = max_a sum_k p_k (r_k + gamma (1 - terminated_k) V(s'_k))``.
    * Action ``s * n_a + a`` is gymnasium action ``a`` at state ``s``; its reward is the
      expected reward ``sum_k p_k r_k`` (catmdp rewards are per action).
    * State labels: grid coordinates ``(row, col)`` for grid worlds (FrozenLake,
      CliffWalking), Taxi's decoded ``(taxi_row, taxi_col, passenger, destination)``,
      else the integer; action labels: the documented names ("LEFT", "DOWN", ...) or
      the integer.
    * ``max_denominator``: if given, return ``M.to_exact(max_denominator)`` (e.g. 3 turns
      FrozenLake's 0.333... into exactly 1/3).
    """
    P = getattr(getattr(env, "unwrapped", env), "P", env)
    if not isinstance(P, Mapping) and not isinstance(P, Sequence):
        raise MDPValidationError("from_gymnasium needs an env with a transition table "
                                 "env.unwrapped.P (a toy-text env) or the table itself")
    n_s = len(P)
    keys = sorted(P.keys()) if isinstance(P, Mapping) else list(range(n_s))
    if keys != list(range(n_s)):
        raise MDPValidationError("P must be indexed by the states 0..n_s-1")
    n_a = len(P[0]) if n_s else 0
    sink = n_s
    psi, rows, cols, vals, R = [], [], [], [], []
    for s in range(n_s):
        acts = P[s]
        akeys = sorted(acts.keys()) if isinstance(acts, Mapping) else list(range(len(acts)))
        if akeys != list(range(n_a)):
            raise MDPValidationError(f"state {s}: actions {akeys} are not 0..{n_a - 1} "
                                     "(gymnasium tables have the same actions at every state)")
        for a in range(n_a):
            j = s * n_a + a
            psi.append(s)
            r = 0.0
            for k, tr in enumerate(acts[a]):
                try:
                    p, s2, rew, term = tr[0], tr[1], tr[2], tr[3]
                    p, s2, rew, term = float(p), int(s2), float(rew), bool(term)
                except (TypeError, ValueError, IndexError) as exc:
                    raise MDPValidationError(f"P[{s}][{a}][{k}] = {tr!r} is not "
                                             f"(prob, next_state, reward, terminated)") from exc
                if not 0 <= s2 < n_s:
                    raise MDPValidationError(f"P[{s}][{a}][{k}]: next state {s2} out of range")
                rows.append(j)
                cols.append(sink if term else s2)
                vals.append(p)
                r += p * rew
            R.append(r)
    n_act = n_s * n_a
    T = sp.csr_array(sp.coo_array((np.asarray(vals, dtype=np.float64),
                                   (np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))),
                                  shape=(n_act, n_s + 1)))
    if state_labels is None:
        state_labels = _gym_state_labels(env, n_s)
    elif len(state_labels) != n_s:
        raise MDPValidationError(f"{len(state_labels)} state labels for {n_s} states")
    sl = tuple(state_labels) + (TERMINAL_LABEL,)
    if action_names is None:
        action_names = GYM_ACTION_NAMES.get(type(getattr(env, "unwrapped", env)).__name__)
        if action_names is not None and len(action_names) != n_a:
            action_names = None
    names = tuple(action_names) if action_names is not None else tuple(range(n_a))
    al = tuple(names[a] for _ in range(n_s) for a in range(n_a))
    M = MDP.from_arrays(n_s + 1, np.asarray(psi, dtype=np.int64).reshape(-1), T, np.asarray(R),
                        state_labels=sl, action_labels=al)
    return M if max_denominator is None else M.to_exact(max_denominator)


def to_gymnasium_P(M: MDP) -> dict:
    """A gymnasium-style table ``P[s][a] = [(prob, next_state, reward, terminated)]``.

    Every state with actions must have the same number n_a of them (the k-th is
    ``M.actions_at(s)[k]``); the reward R(a) is put on each of a's transitions.  A
    transition into a state without actions has ``terminated=True``; a state without
    actions gets n_a zero-reward self-loops with ``terminated=True`` (gymnasium's own
    convention for holes and goals).  ``from_gymnasium(to_gymnasium_P(M))`` has the same
    values as M (plus the sink).
    """
    counts = M.action_counts
    nz = np.unique(counts[counts > 0])
    if len(nz) > 1:
        s = int(np.flatnonzero(counts == nz[0])[0])
        raise MDPValidationError(f"gymnasium tables need the same number of actions at every state: "
                                 f"{M.state_name(s)} has {nz[0]}, others up to {nz[-1]}")
    n_a = int(nz[0]) if len(nz) else 1
    term = counts == 0
    P: dict = {}
    rew = M.R
    for s in range(M.n_states):
        if term[s]:
            P[s] = {a: [(1.0, s, 0.0, True)] for a in range(n_a)}
            continue
        P[s] = {}
        for k, a in enumerate(M.actions_at(s)):
            lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
            P[s][k] = [(float(p), int(c), float(rew[a]), bool(term[c]))
                       for c, p in zip(M.T.indices[lo:hi], M.T.data[lo:hi], strict=True)]
    return P


# ============================================================ pymdptoolbox


def _dense(x) -> np.ndarray:
    return x.toarray() if sp.issparse(x) else np.asarray(x, dtype=np.float64)


def from_pymdptoolbox(P, R, *, state_labels=None, action_names=None) -> MDP:
    """An MDP from pymdptoolbox's (P, R).

    ``P``: an (A, S, S) array or a list of A (S x S) matrices (dense or scipy sparse),
    ``P[a][s, s']`` the probability of s -> s' under action a.  ``R``: an (S, A) array
    of expected rewards, an (S,) vector of state rewards (the same for every action), or,
    as pymdptoolbox allows, an (A, S, S) array / list of (S x S) matrices of transition
    rewards, whose expectation ``sum_s' P[a][s, s'] R[a][s, s']`` is taken.
    A = S x actions: action ``s * n_a + a`` is pymdptoolbox action ``a`` at state ``s``.
    """
    try:
        mats = [sp.csr_array(m) if sp.issparse(m) else sp.csr_array(np.asarray(m, dtype=np.float64))
                for m in (list(P) if not isinstance(P, np.ndarray) else [P[a] for a in range(P.shape[0])])]
    except (TypeError, ValueError) as exc:
        raise MDPValidationError(f"P must be an (A, S, S) array or a list of (S x S) matrices: {exc}") from exc
    n_a = len(mats)
    if n_a == 0:
        raise MDPValidationError("P has no actions")
    n_s = mats[0].shape[0]
    for a, m in enumerate(mats):
        if m.shape != (n_s, n_s):
            raise MDPValidationError(f"P[{a}] has shape {m.shape}, expected ({n_s}, {n_s})")
    if isinstance(R, np.ndarray) or not isinstance(R, Sequence) or sp.issparse(R):
        Rs = None if (sp.issparse(R) or np.ndim(R) != 3) else [np.asarray(R[a], float) for a in range(len(R))]
    else:
        Rs = list(R) if len(R) == n_a and all(np.ndim(r) == 2 or sp.issparse(r) for r in R) else None
    if Rs is not None:
        if len(Rs) != n_a:
            raise MDPValidationError(f"R has {len(Rs)} reward matrices for {n_a} actions")
        Rsa = np.empty((n_s, n_a))
        for a in range(n_a):
            Ra = _dense(Rs[a])
            if Ra.shape != (n_s, n_s):
                raise MDPValidationError(f"R[{a}] has shape {Ra.shape}, expected ({n_s}, {n_s})")
            Rsa[:, a] = np.asarray((mats[a].multiply(Ra)).sum(axis=1)).ravel()
    else:
        Rsa = _dense(R)
        if Rsa.shape == (n_s,):
            Rsa = np.repeat(Rsa[:, None], n_a, axis=1)
        if Rsa.shape != (n_s, n_a):
            raise MDPValidationError(f"R has shape {Rsa.shape}; expected (S, A) = ({n_s}, {n_a}), "
                                     f"(S,) or (A, S, S)")
    # row s*n_a + a of the stacked matrix is P[a][s, :]
    T = sp.vstack(mats, format="csr")  # row a*n_s + s
    perm = (np.arange(n_a)[None, :] * n_s + np.arange(n_s)[:, None]).ravel()
    T = sp.csr_array(T[perm])
    psi = np.repeat(np.arange(n_s, dtype=np.int64), n_a)
    al = None
    if action_names is not None:
        if len(action_names) != n_a:
            raise MDPValidationError(f"{len(action_names)} action names for {n_a} actions")
        al = tuple(action_names[a] for _ in range(n_s) for a in range(n_a))
    return MDP.from_arrays(n_s, psi, T, Rsa.reshape(-1), state_labels=state_labels, action_labels=al)


PAD_OPTIONS = (None, "self_loop", "self_loop_penalty")
"""``to_pymdptoolbox`` padding modes; ``"self_loop_penalty"`` is an alias of ``"self_loop"``."""


def to_pymdptoolbox(M: MDP, pad: str | None = None, pad_reward: float | None = None,
                    sparse: bool = False):
    """(P, R) for pymdptoolbox: P of shape (k, S, S) (or a list of k csr matrices if
    ``sparse``), R of shape (S, k), k = the largest number of actions at a state; the
    j-th pymdptoolbox action at s is ``M.actions_at(s)[j]``.

    pymdptoolbox needs k actions at every state; catmdp does not.  Padding is explicit:

    * ``pad=None`` (default): raise ``MDPValidationError`` naming the first state that
      lacks its j-th action.
    * ``pad="self_loop"`` (alias ``"self_loop_penalty"``): every missing action becomes a self-loop.  At a state with
      no actions (terminal, value 0) its reward is 0, which keeps value 0 exactly.  At a
      state with some actions it gets ``pad_reward``, by default
      ``min(0, min R) - 1``: then r_pad < (1 - gamma) v*(s) for every gamma in [0, 1)
      (since v*(s) >= min(0, min R) / (1 - gamma)), so a padded action is never optimal
      and v* is unchanged.  A user ``pad_reward`` must be finite (-inf is not a reward).
    """
    if pad not in PAD_OPTIONS:
        raise ValueError(f"pad must be one of {PAD_OPTIONS}, got {pad!r}")
    counts = M.action_counts
    k = int(counts.max()) if M.n_states else 0
    if k == 0:
        raise MDPValidationError("the MDP has no actions; pymdptoolbox needs at least one")
    short = np.flatnonzero(counts < k)
    if len(short) and pad is None:
        s = int(short[0])
        raise MDPValidationError(
            f"pymdptoolbox needs {k} actions at every state, but {M.state_name(s)} has "
            f"{int(counts[s])}: it lacks its action number {int(counts[s])} (0-based) "
            f"({len(short)} states are short); pass pad='self_loop' to add self-loops")
    if pad_reward is None:
        pad_reward = min(0.0, float(M.R.min()) if M.n_actions else 0.0) - 1.0
    pad_reward = float(pad_reward)
    if not np.isfinite(pad_reward):
        raise MDPValidationError(f"pad_reward = {pad_reward} must be finite")
    n = M.n_states
    order, starts = M.action_order, M.action_starts
    # local index of each action at its state
    local = np.empty(M.n_actions, dtype=np.int64)
    local[order] = np.arange(M.n_actions) - np.repeat(starts[:-1], counts)
    Rout = np.zeros((n, k))
    Rout[M.psi, local] = M.R
    mats = []
    for j in range(k):
        acts = order[starts[:-1][counts > j] + j]
        Tj = M.T[acts]
        coo = Tj.tocoo()
        rows = M.psi[acts][coo.row]
        missing = np.flatnonzero(counts <= j)
        r_all = np.concatenate([rows, missing])
        c_all = np.concatenate([coo.col.astype(np.int64), missing])
        d_all = np.concatenate([coo.data, np.ones(len(missing))])
        Rout[missing, j] = np.where(counts[missing] == 0, 0.0, pad_reward)
        mats.append(sp.csr_array(sp.coo_array((d_all, (r_all, c_all)), shape=(n, n))))
    if sparse:
        return [sp.csr_matrix(m) for m in mats], Rout
    return np.stack([m.toarray() for m in mats]), Rout


# ============================================================== PRISM / Storm


def _fmt_float(x: float) -> str:
    # repr is the shortest string that round-trips the float64 exactly (<= 17 digits)
    return repr(float(x))


def write_prism(M: MDP, prefix, init: int | Sequence[int] = 0, labels: Mapping | None = None) -> dict:
    """Write M in Storm's explicit format: ``prefix.tra``, ``prefix.lab``, ``prefix.trew``.

    * ``.tra``: a line ``mdp``, then ``s k s' p`` per transition, sorted by state s and
      choice k (the k-th action ``M.actions_at(s)[k]``).  Probabilities are decimals:
      ``repr(float)``, the shortest decimal that round-trips the float64 (<= 17
      significant digits).  Storm 2.0's explicit parser does **not** read rationals: we
      measured that ``1/2`` is silently read as 1.  So for an exact MDP the exact values
      go to sidecar files ``prefix.rtra``/``prefix.rtrew`` (same lines, ``p/q``), which
      ``read_prism`` prefers.
    * ``.lab``: ``#DECLARATION`` / ``#END`` then ``s label...`` lines; ``init`` marks
      ``init`` (state 0 unless given); states without actions get ``TERMINAL_LABEL``.
      Storm needs a choice at every state, so each state without actions is written
      with one zero-reward self-loop; ``read_prism`` removes the single self-loop of
      every state labelled ``TERMINAL_LABEL``.  ``labels``: extra {name: states}.
    * ``.trew``: ``s k s' r`` (no header) with R(a) on every transition of a (nonzero
      rewards only), so Storm's expected choice reward is R(a).

    Returns the paths written.  State and action labels of M are not written.
    """
    prefix = str(prefix)
    order, starts, counts = M.action_order, M.action_starts, M.action_counts
    T = M.T
    tra, trew, rtra, rtrew = ["mdp"], [], ["mdp"], []
    for s in range(M.n_states):
        if counts[s] == 0:
            tra.append(f"{s} 0 {s} 1")
            rtra.append(f"{s} 0 {s} 1")
            continue
        for k, a in enumerate(order[starts[s]:starts[s + 1]]):
            lo, hi = T.indptr[a], T.indptr[a + 1]
            r = float(M.R[a])
            for idx in range(lo, hi):
                c = int(T.indices[idx])
                tra.append(f"{s} {k} {c} {_fmt_float(T.data[idx])}")
                if r != 0.0:
                    trew.append(f"{s} {k} {c} {_fmt_float(r)}")
                if M.is_exact:
                    rtra.append(f"{s} {k} {c} {Fraction(int(M.T_num[idx]), int(M.T_den[a]))}")
                    if M.R_exact[a] != 0:
                        rtrew.append(f"{s} {k} {c} {M.R_exact[a]}")
    inits = [init] if isinstance(init, (int, np.integer)) else list(init)
    labs: dict[str, list[int]] = {"init": [int(i) for i in inits]}
    labs[TERMINAL_LABEL] = [int(s) for s in np.flatnonzero(counts == 0)]
    for name, states in (labels or {}).items():
        if name in ("init", TERMINAL_LABEL) or not str(name).isidentifier():
            raise ValueError(f"label {name!r} is reserved or not an identifier")
        labs[str(name)] = [int(s) for s in states]
    for name, states in labs.items():
        bad = [s for s in states if not 0 <= s < M.n_states]
        if bad:
            raise MDPValidationError(f"label {name!r}: state {bad[0]} out of range")
    per_state: dict[int, list[str]] = {}
    for name, states in labs.items():
        for s in states:
            per_state.setdefault(s, []).append(name)
    lab = ["#DECLARATION", " ".join(labs), "#END"]
    lab += [f"{s} {' '.join(per_state[s])}" for s in sorted(per_state)]
    paths = {"tra": prefix + ".tra", "lab": prefix + ".lab", "trew": prefix + ".trew"}
    files = {"tra": tra, "lab": lab, "trew": trew}
    if M.is_exact:
        paths.update(rtra=prefix + ".rtra", rtrew=prefix + ".rtrew")
        files.update(rtra=rtra, rtrew=rtrew)
    else:
        for ext in ("rtra", "rtrew"):  # stale exact sidecars would shadow the new float files
            if os.path.exists(prefix + "." + ext):
                os.remove(prefix + "." + ext)
    for key, lines in files.items():
        atomic_write_bytes(paths[key], ("\n".join(lines) + "\n").encode())
    return paths


def atomic_write_bytes(path, data: bytes) -> None:
    """Write a file atomically: a temporary file in the same folder, fsync, os.replace.
    A crash leaves either the old file or the new one, never a partial one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _read_lines(path: str) -> list[str]:
    try:
        with open(path) as fh:
            return fh.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"cannot read {path}: {exc}") from exc


def prism_labels(prefix) -> dict[str, list[int]]:
    """The labels of ``prefix.lab``: {name: sorted states}."""
    path = str(prefix) + ".lab"
    lines = [ln.strip() for ln in _read_lines(path)]
    try:
        i0, i1 = lines.index("#DECLARATION"), lines.index("#END")
    except ValueError as exc:
        raise FileFormatError(f"{path}: needs #DECLARATION and #END lines") from exc
    names = " ".join(lines[i0 + 1:i1]).split()
    out: dict[str, list[int]] = {n: [] for n in names}
    for no, ln in enumerate(lines[i1 + 1:], start=i1 + 2):
        if not ln:
            continue
        parts = ln.split()
        try:
            s = int(parts[0])
        except ValueError as exc:
            raise FileFormatError(f"{path}:{no}: expected 'state label...', got {ln!r}") from exc
        for n in parts[1:]:
            if n not in out:
                raise FileFormatError(f"{path}:{no}: label {n!r} is not declared")
            out[n].append(s)
    return {n: sorted(v) for n, v in out.items()}


def _parse_rows(path: str, header: bool, exact: bool) -> list[tuple[int, int, int, object]]:
    lines = _read_lines(path)
    out: list[tuple[int, int, int, object]] = []
    start = 0
    if header:
        if not lines or lines[0].strip() != "mdp":
            raise FileFormatError(f"{path}: first line must be 'mdp' (only MDPs are supported), "
                                  f"got {lines[0].strip() if lines else '(empty file)'!r}")
        start = 1
    for no, ln in enumerate(lines[start:], start=start + 1):
        parts = ln.split()
        if not parts:
            continue
        if len(parts) not in (4, 5):
            raise FileFormatError(f"{path}:{no}: expected 's choice s2 value', got {ln!r}")
        try:
            s, k, c = int(parts[0]), int(parts[1]), int(parts[2])
            v = Fraction(parts[3]) if exact else float(parts[3])
        except (ValueError, ZeroDivisionError) as exc:
            raise FileFormatError(f"{path}:{no}: bad number in {ln!r}") from exc
        if min(s, k, c) < 0:
            raise FileFormatError(f"{path}:{no}: negative index in {ln!r}")
        out.append((s, k, c, v))
    return out


def read_prism(prefix, exact: bool | None = None) -> MDP:
    """Read an MDP written by ``write_prism`` (or any Storm explicit ``.tra`` of an MDP,
    with optional ``.trew`` transition rewards and ``.lab``).

    ``exact=None`` reads the exact sidecars ``prefix.rtra``/``.rtrew`` when present;
    ``exact=True`` requires them; ``exact=False`` reads the decimal files.  The single
    zero-reward self-loop of each state labelled ``TERMINAL_LABEL`` is removed (undoing
    ``write_prism``).  R(a) = sum_s' p(s') r(s, k, s').  Labels: ``prism_labels``.
    """
    prefix = str(prefix)
    have_exact = os.path.exists(prefix + ".rtra")
    if exact is None:
        exact = have_exact
    if exact and not have_exact:
        raise FileFormatError(f"{prefix}.rtra not found (exact values are written only for exact MDPs)")
    tra = _parse_rows(prefix + (".rtra" if exact else ".tra"), True, exact)
    rew_path = prefix + (".rtrew" if exact else ".trew")
    trew = _parse_rows(rew_path, False, exact) if os.path.exists(rew_path) else []
    terminal = set(prism_labels(prefix).get(TERMINAL_LABEL, [])) if os.path.exists(prefix + ".lab") else set()
    n = max([max(s, c) for s, _, c, _ in tra], default=-1) + 1
    choices: dict[tuple[int, int], dict[int, Any]] = {}
    for s, k, c, p in tra:
        row = choices.setdefault((s, k), {})
        if c in row:
            raise FileFormatError(f"{prefix}.tra: transition {s} {k} {c} appears twice")
        row[c] = p
    for s, k, c, _ in trew:
        if c not in choices.get((s, k), {}):
            raise FileFormatError(f"{rew_path}: reward for a missing transition {s} {k} {c}")
    rew: dict[tuple[int, int], Any] = {}
    for s, k, c, r in trew:
        rew[(s, k)] = rew.get((s, k), 0) + choices[(s, k)][c] * r
    for s in terminal:
        if s >= n:
            raise FileFormatError(f"{prefix}.lab: terminal state {s} has no transitions")
        ks = [k for (t, k) in choices if t == s]
        if ks != [0] or choices[(s, 0)] != {s: 1} or rew.get((s, 0), 0) != 0:
            raise FileFormatError(f"{prefix}: state {s} is labelled {TERMINAL_LABEL!r} but is not a "
                                  f"single zero-reward self-loop")
        del choices[(s, 0)]
    keys = sorted(choices)
    for s in range(n):
        ks = [k for (t, k) in keys if t == s]
        if s not in terminal and not ks:
            raise FileFormatError(f"{prefix}.tra: state {s} has no choices and is not labelled "
                                  f"{TERMINAL_LABEL!r}")
    psi = np.asarray([s for s, _ in keys], dtype=np.int64)
    rows = [choices[key] for key in keys]
    R = [rew.get(key, 0) for key in keys]
    try:
        if exact:
            indptr, indices, num, den = ex.rows_from_fractions(rows)
            Tn = sp.csr_array((num, indices, indptr), shape=(len(rows), n))
            return MDP.from_exact(n, psi, Tn, den, R)
        T = sp.lil_array((len(rows), n))
        for i, r in enumerate(rows):
            for c, p in r.items():
                T[i, c] = p
        return MDP.from_arrays(n, psi, T.tocsr(), np.asarray(R, dtype=np.float64))
    except MDPValidationError as exc:
        raise MDPValidationError(f"{prefix}: {exc}") from exc


# ================================================================= networkx


def to_networkx(M: MDP) -> nx.DiGraph:
    """M as a bipartite DiGraph.

    State nodes ``("s", i)`` (``kind="state"``, ``label``); action nodes ``("a", j)``
    (``kind="action"``, ``label``, ``reward`` float, and ``reward_exact`` 'p/q' string on
    exact MDPs); an edge ``("s", psi(j)) -> ("a", j)`` per action and ``("a", j) ->
    ("s", i)`` per transition with ``probability`` (float; plus ``probability_exact``).
    Graph attributes: ``n_states``, ``n_actions``, ``exact``.  Inverse: ``from_networkx``.
    """
    G = nx.DiGraph(n_states=M.n_states, n_actions=M.n_actions, exact=M.is_exact)
    for i in range(M.n_states):
        G.add_node(("s", i), kind="state", label=None if M.state_labels is None else M.state_labels[i])
    for j in range(M.n_actions):
        attrs = dict(kind="action", label=None if M.action_labels is None else M.action_labels[j],
                     reward=float(M.R[j]))
        if M.is_exact:
            attrs["reward_exact"] = str(M.R_exact[j])
        G.add_node(("a", j), **attrs)
        G.add_edge(("s", int(M.psi[j])), ("a", j))
        lo, hi = M.T.indptr[j], M.T.indptr[j + 1]
        for idx in range(lo, hi):
            e: dict[str, object] = dict(probability=float(M.T.data[idx]))
            if M.is_exact:
                e["probability_exact"] = str(Fraction(int(M.T_num[idx]), int(M.T_den[j])))
            G.add_edge(("a", j), ("s", int(M.T.indices[idx])), **e)
    return G


def from_networkx(G: nx.DiGraph) -> MDP:
    """The MDP of a graph in ``to_networkx``'s form (exact if every action node carries
    ``reward_exact`` and every transition ``probability_exact``)."""
    try:
        states = sorted(i for k, i in G.nodes if k == "s")
        actions = sorted(j for k, j in G.nodes if k == "a")
    except (TypeError, ValueError) as exc:
        raise MDPValidationError("nodes must be ('s', i) and ('a', j)") from exc
    n, na = len(states), len(actions)
    if states != list(range(n)) or actions != list(range(na)):
        raise MDPValidationError("state nodes must be ('s', 0..n-1) and action nodes ('a', 0..m-1)")
    psi = np.zeros(na, dtype=np.int64)
    rows: list[dict] = []
    exact = all("reward_exact" in G.nodes[("a", j)] for j in range(na))
    for j in range(na):
        pre = [u for u in G.predecessors(("a", j))]
        if len(pre) != 1 or pre[0][0] != "s":
            raise MDPValidationError(f"action node ('a', {j}) needs exactly one state predecessor")
        psi[j] = pre[0][1]
        row = {}
        for _, v, d in G.out_edges(("a", j), data=True):
            if exact and "probability_exact" not in d:
                exact = False
            row[v[1]] = d.get("probability_exact") if exact else d["probability"]
        rows.append(row)
    sl_list = [G.nodes[("s", i)].get("label") for i in range(n)]
    al_list = [G.nodes[("a", j)].get("label") for j in range(na)]
    sl = None if all(x is None for x in sl_list) else sl_list
    al = None if all(x is None for x in al_list) else al_list
    if exact:
        rows_f = []
        for j, r in enumerate(rows):
            if any(isinstance(p, float) for p in r.values()):
                exact = False
                break
            rows_f.append({c: ex.to_fraction(p, f"action {j}") for c, p in r.items()})
    if exact:
        indptr, indices, num, den = ex.rows_from_fractions(rows_f)
        Tn = sp.csr_array((num, indices, indptr), shape=(na, n))
        R = [G.nodes[("a", j)]["reward_exact"] for j in range(na)]
        return MDP.from_exact(n, psi, Tn, den, R, state_labels=sl, action_labels=al)
    T = sp.lil_array((na, n))
    for j, r in enumerate(rows):
        for c in r:
            T[j, c] = float(G.edges[("a", j), ("s", c)]["probability"])
    R = [float(G.nodes[("a", j)].get("reward", 0.0)) for j in range(na)]
    return MDP.from_arrays(n, psi, T.tocsr(), R, state_labels=sl, action_labels=al)


def diagram_to_networkx(obj, include_composite: bool = True) -> nx.MultiDiGraph:
    """Any diagram of MDPs as a light networkx MultiDiGraph (no MDP objects inside).

    ``obj``: a ``ZigZag``, a ``Colimit`` or a diagram MultiDiGraph (nodes with ``mdp``,
    edges with ``morphism``).  Nodes keep their keys, with ``n_states``, ``n_actions``,
    ``n_transitions``, ``name`` (``repr`` of the key); edges get ``kind``: ``"full"``
    (a full subprocess), ``"subprocess"`` (injective, not full) or ``"other"``, plus
    ``n_states_source``.  For a ZigZag or Colimit with ``include_composite``, the apex is
    added as node ``"colimit"`` with ``kind="leg"`` edges from the visible objects.
    """
    from .colimit import Colimit
    from .zigzag import ZigZag

    colim = None
    if isinstance(obj, ZigZag):
        D = obj.diagram()
        colim = obj.composite() if include_composite else None
    elif isinstance(obj, Colimit):
        D = obj.diagram
        colim = obj if include_composite else None
    elif isinstance(obj, nx.Graph):
        D = obj
    else:
        raise TypeError(f"expected a ZigZag, Colimit or diagram graph, got {type(obj).__name__}")
    G = nx.MultiDiGraph()

    def add(key, M: MDP, role):
        G.add_node(key, n_states=M.n_states, n_actions=M.n_actions, n_transitions=int(M.T.nnz),
                   name=repr(key) if not isinstance(key, str) else key, role=role)

    for v, d in D.nodes(data=True):
        add(v, d["mdp"], "object")
    for u, v, d in D.edges(data=True):
        m = d["morphism"]
        G.add_edge(u, v, kind=m.kind(), injective=m.is_injective())
    if colim is not None:
        add("colimit", colim.apex, "apex")
        for v in colim.visible:
            m = colim.leg(v)
            G.add_edge(v, "colimit", kind="leg", injective=m.is_injective())
    return G


# ================================================================== native npz

FORMAT_NAME = "catmdp-npz"
FORMAT_VERSION = 1
"""Version of the native .npz layout written by ``save``; ``load`` reads versions <= it."""


def _label_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, (tuple, frozenset)):
        return list(o)
    raise TypeError(f"label {o!r} of type {type(o).__name__} is not JSON-serializable")


def _to_json_bytes(obj) -> np.ndarray:
    try:
        text = json.dumps(obj, default=_label_default)
    except (TypeError, ValueError) as exc:
        raise MDPValidationError(f"cannot save labels: {exc}; labels must be ints, floats, strings, "
                                 "None or tuples of those") from exc
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8).copy()


def _tuplify(x):
    return tuple(_tuplify(y) for y in x) if isinstance(x, list) else x


def _from_json_bytes(arr: np.ndarray):
    obj = json.loads(np.asarray(arr, dtype=np.uint8).tobytes().decode("utf-8"))
    return None if obj is None else tuple(_tuplify(x) for x in obj)


def _mdp_arrays(M: MDP, p: str) -> dict:
    out = {
        p + "n_states": np.asarray(M.n_states, dtype=np.int64),
        p + "psi": M.psi.astype(np.int64),
        p + "indptr": M.T.indptr.astype(np.int64),
        p + "indices": M.T.indices.astype(np.int64),
        p + "state_labels": _to_json_bytes(None if M.state_labels is None else list(M.state_labels)),
        p + "action_labels": _to_json_bytes(None if M.action_labels is None else list(M.action_labels)),
        p + "exact": np.asarray(M.is_exact),
    }
    if M.is_exact:
        out[p + "T_num"] = M.T_num.astype(np.int64)
        out[p + "T_den"] = M.T_den.astype(np.int64)
        # reward numerators/denominators may exceed int64: decimal strings
        out[p + "R_num"] = np.array([str(r.numerator) for r in M.R_exact] or [""], dtype=str)[:M.n_actions]
        out[p + "R_den"] = np.array([str(r.denominator) for r in M.R_exact] or [""], dtype=str)[:M.n_actions]
    else:
        out[p + "T_data"] = M.T.data.astype(np.float64)
        out[p + "R"] = M.R.astype(np.float64)
    return out


def _get(z, key: str, kind: str | None = None, ndim: int | None = None) -> np.ndarray:
    if key not in z:
        raise FileFormatError(f"missing array {key!r}")
    a = z[key]
    if kind is not None and a.dtype.kind not in kind:
        raise FileFormatError(f"array {key!r} has dtype {a.dtype}, expected kind {kind!r}")
    if ndim is not None and a.ndim != ndim:
        raise FileFormatError(f"array {key!r} has {a.ndim} dimensions, expected {ndim}")
    return a


def _mdp_from(z, p: str) -> MDP:
    n = int(_get(z, p + "n_states", "iu", 0))
    psi = _get(z, p + "psi", "iu", 1).astype(np.int64)
    indptr = _get(z, p + "indptr", "iu", 1).astype(np.int64)
    indices = _get(z, p + "indices", "iu", 1).astype(np.int64)
    sl = _from_json_bytes(_get(z, p + "state_labels", "u", 1))
    al = _from_json_bytes(_get(z, p + "action_labels", "u", 1))
    exact = bool(_get(z, p + "exact", "b", 0))
    na = len(psi)
    if n < 0 or len(indptr) != na + 1 or indptr[0] != 0 or np.any(np.diff(indptr) < 0) \
            or indptr[-1] != len(indices) or (len(indices) and (indices.min() < 0 or indices.max() >= n)):
        raise FileFormatError("inconsistent sparse transition structure (indptr/indices)")
    if exact:
        num = _get(z, p + "T_num", "i", 1).astype(np.int64)
        den = _get(z, p + "T_den", "i", 1).astype(np.int64)
        rn, rd = _get(z, p + "R_num", "U", 1), _get(z, p + "R_den", "U", 1)
        if len(num) != len(indices) or len(den) != na or len(rn) != na or len(rd) != na:
            raise FileFormatError("exact arrays do not match the transition structure")
        if np.any(den <= 0):
            raise FileFormatError("non-positive row denominator")
        R = np.empty(na, dtype=object)
        for a in range(na):
            R[a] = Fraction(int(rn[a]), int(rd[a]))
        T = sp.csr_array((np.zeros(len(indices)), indices, indptr), shape=(na, n))
        if not T.has_sorted_indices:
            raise FileFormatError("transition indices are not sorted")
        return _exact_mdp(n, psi, indptr, indices, num, den, R, sl, al)
    data = _get(z, p + "T_data", "f", 1).astype(np.float64)
    R = _get(z, p + "R", "f", 1).astype(np.float64)
    if len(data) != len(indices):
        raise FileFormatError("transition data does not match the transition structure")
    T = sp.csr_array((data, indices, indptr), shape=(na, n))
    if not T.has_canonical_format:
        raise FileFormatError("transition matrix is not in canonical (sorted, no duplicates) form")
    return MDP(n, psi, T, R, sl, al)


def _morphism_arrays(m: Morphism, p: str) -> dict:
    return {p + "f": m.f.astype(np.int64), p + "g": m.g.astype(np.int64)}


def save(obj, path) -> Path:
    """Save an ``MDP``, ``Morphism`` (with its source and target) or ``ZigZag`` (components,
    interface objects N_i and both interface maps) to one ``.npz`` file at exactly ``path``.

    Plain arrays only (read back with ``allow_pickle=False``): labels as UTF-8 JSON in a
    uint8 array (tuples become lists and are restored as tuples), exact MDPs as int64
    numerators/denominators and rewards as decimal strings (they may exceed int64),
    plus ``format``, ``version`` and ``kind`` fields.  The write is atomic (a temporary
    file in the same directory, then ``os.replace``).
    """
    from .zigzag import ZigZag

    if isinstance(obj, MDP):
        kind, arrays = "MDP", _mdp_arrays(obj, "mdp/")
    elif isinstance(obj, Morphism):
        kind = "Morphism"
        arrays = {**_mdp_arrays(obj.source, "source/"), **_mdp_arrays(obj.target, "target/"),
                  **_morphism_arrays(obj, "map/")}
    elif isinstance(obj, ZigZag):
        kind = "ZigZag"
        arrays = {"n_components": np.asarray(len(obj.components), dtype=np.int64),
                  "atol": np.asarray(obj.atol, dtype=np.float64)}
        for i, M in enumerate(obj.components):
            arrays.update(_mdp_arrays(M, f"M{i}/"))
        for i, (left, right) in enumerate(obj.interfaces):
            arrays.update(_mdp_arrays(left.source, f"N{i}/"))
            arrays.update(_morphism_arrays(left, f"left{i}/"))
            arrays.update(_morphism_arrays(right, f"right{i}/"))
    else:
        raise TypeError(f"save() takes an MDP, Morphism or ZigZag, got {type(obj).__name__}")
    arrays.update(format=np.array(FORMAT_NAME), version=np.asarray(FORMAT_VERSION, dtype=np.int64),
                  kind=np.array(kind))
    path = Path(path)
    buf = BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load(path, kind: str | None = None):
    """Load what ``save`` wrote: an ``MDP``, ``Morphism`` or ``ZigZag``.

    ``kind`` ("MDP", "Morphism", "ZigZag"): if given, a file of another kind is an error.
    Missing, truncated, corrupt (zip CRC), foreign, newer-version or inconsistent files
    raise ``FileFormatError`` naming the file and the problem.  A loaded Morphism is not
    re-checked (call ``.check()``); a ZigZag is validated by its constructor.
    """
    from .zigzag import ZigZag

    path = Path(path)
    where = str(path)
    try:
        z = np.load(path, allow_pickle=False)
    except FileNotFoundError as exc:
        raise FileFormatError(f"{where}: no such file") from exc
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise FileFormatError(f"{where}: not a catmdp .npz file (unreadable, truncated or "
                              f"corrupt): {exc}") from exc
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise FileFormatError(f"{where}: a single .npy array, not a catmdp .npz file")
    try:
        with z:
            try:
                fmt = str(_get(z, "format", "U", 0))
            except FileFormatError as exc:
                raise FileFormatError(f"not a catmdp file ({exc})") from exc
            if fmt != FORMAT_NAME:
                raise FileFormatError(f"format is {fmt!r}, not {FORMAT_NAME!r}")
            version = int(_get(z, "version", "iu", 0))
            if not 1 <= version <= FORMAT_VERSION:
                raise FileFormatError(f"format version {version} is not supported (this catmdp reads "
                                      f"versions 1..{FORMAT_VERSION})")
            k = str(_get(z, "kind", "U", 0))
            if kind is not None and k != kind:
                raise FileFormatError(f"holds a {k}, expected a {kind}")
            if k == "MDP":
                return _mdp_from(z, "mdp/")
            if k == "Morphism":
                src, tgt = _mdp_from(z, "source/"), _mdp_from(z, "target/")
                return Morphism(src, tgt, _get(z, "map/f", "iu", 1), _get(z, "map/g", "iu", 1))
            if k == "ZigZag":
                nc = int(_get(z, "n_components", "iu", 0))
                if not 1 <= nc <= 100_000:
                    raise FileFormatError(f"bad component count {nc}")
                comps = [_mdp_from(z, f"M{i}/") for i in range(nc)]
                ifs = []
                for i in range(nc - 1):
                    N = _mdp_from(z, f"N{i}/")
                    ifs.append((Morphism(N, comps[i], _get(z, f"left{i}/f", "iu", 1), _get(z, f"left{i}/g", "iu", 1)),
                                Morphism(N, comps[i + 1], _get(z, f"right{i}/f", "iu", 1),
                                         _get(z, f"right{i}/g", "iu", 1))))
                return ZigZag(tuple(comps), tuple(ifs), float(_get(z, "atol", "f", 0)))
            raise FileFormatError(f"unknown kind {k!r}")
    except FileFormatError as exc:
        raise FileFormatError(f"{where}: {exc}") from exc
    except (CatMDPError, OSError, ValueError, EOFError, KeyError, IndexError, TypeError, OverflowError,
            zipfile.BadZipFile, zlib.error, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{where}: corrupt or inconsistent catmdp file: "
                              f"{type(exc).__name__}: {exc}") from exc
