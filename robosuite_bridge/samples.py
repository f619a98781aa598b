"""Sample storage (resumable, atomic npz) and count-based estimators.

A *sample* is one simulator control step: the continuous feature vector before and
after (``discretize.FEATURES``), the phase (0 reach, 1 lift), the discrete action,
and robosuite's success flag after the step.  Samples are stored per episode in
``ep_XXXXXX.npz`` (written to a temp file, then ``os.replace``: a killed run leaves
either the whole episode or nothing) and loaded with ``allow_pickle=False``.

Estimation: for each (cell, action) with n > 0 samples, ``T`` is the exact empirical
distribution k/n over next cells, ``R`` the mean observed reward rounded to a
rational with denominator <= ``max_denominator`` (``Fraction(mean).limit_denominator``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from catmdp.errors import ConfigurationError
from catmdp.io import atomic_write_bytes

__all__ = ["NO_PESSIMISM", "Estimate", "EpisodeSamples", "Pessimism", "SampleStore", "atomic_write_bytes", "estimate"]

N_FEAT = 12


@dataclass
class EpisodeSamples:
    """One episode's samples (arrays of equal length n)."""

    F: np.ndarray        # (n, 12) features before (discretize.FEATURES)
    F2: np.ndarray       # (n, 12) features after
    phase: np.ndarray    # (n,) int8: 0 reach, 1 lift
    action: np.ndarray   # (n,) int16 discrete action in that phase
    success: np.ndarray  # (n,) bool: robosuite's _check_success() after the step

    @classmethod
    def empty(cls) -> EpisodeSamples:
        return cls(np.zeros((0, N_FEAT)), np.zeros((0, N_FEAT)), np.zeros(0, np.int8),
                   np.zeros(0, np.int16), np.zeros(0, bool))

    def __len__(self) -> int:
        return len(self.phase)

    @classmethod
    def concat(cls, eps) -> EpisodeSamples:
        eps = list(eps)
        if not eps:
            return cls.empty()
        return cls(*(np.concatenate([getattr(e, k) for e in eps]) for k in
                     ("F", "F2", "phase", "action", "success")))

    def select(self, mask) -> EpisodeSamples:
        return EpisodeSamples(self.F[mask], self.F2[mask], self.phase[mask], self.action[mask],
                              self.success[mask])


def _pad(F: np.ndarray) -> np.ndarray:
    """Files written before the velocity columns existed have 9 columns: pad with NaN."""
    F = np.asarray(F, dtype=np.float64).reshape(len(F), -1)
    if F.shape[1] < N_FEAT:
        F = np.hstack([F, np.full((len(F), N_FEAT - F.shape[1]), np.nan)])
    return F


class SampleStore:
    """A directory of per-episode npz files plus ``meta.json``; resumable."""

    def __init__(self, root):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def path(self, episode: int) -> Path:
        return self.root / f"ep_{episode:06d}.npz"

    def episodes(self) -> list[int]:
        out = []
        for p in self.root.glob("ep_*.npz"):
            try:
                out.append(int(p.stem[3:]))
            except ValueError:
                continue
        return sorted(out)

    def write(self, episode: int, s: EpisodeSamples, resets: int = 1) -> None:
        import io

        buf = io.BytesIO()
        np.savez(buf, F=s.F.astype(np.float64), F2=s.F2.astype(np.float64),
                 phase=s.phase.astype(np.int8), action=s.action.astype(np.int16),
                 success=s.success.astype(bool), resets=np.int64(resets))
        atomic_write_bytes(self.path(episode), buf.getvalue())

    def read(self, episode: int) -> tuple[EpisodeSamples, int]:
        with np.load(self.path(episode), allow_pickle=False) as z:
            s = EpisodeSamples(_pad(z["F"]), _pad(z["F2"]), z["phase"], z["action"], z["success"])
            return s, int(z["resets"])

    def load_all(self) -> tuple[EpisodeSamples, int, int]:
        """(all samples, number of episodes, number of resets), episodes in order; stops at
        the first gap so a resumed run continues from a consistent prefix."""
        eps, resets, n = [], 0, 0
        for k, ep in enumerate(self.episodes()):
            if ep != k:
                break
            s, r = self.read(ep)
            eps.append(s)
            resets += r
            n += 1
        return EpisodeSamples.concat(eps), n, resets

    def write_meta(self, meta: dict) -> None:
        atomic_write_bytes(self.root / "meta.json", json.dumps(meta, indent=1, sort_keys=True).encode())

    def read_meta(self) -> dict | None:
        p = self.root / "meta.json"
        return json.loads(p.read_text()) if p.exists() else None


@dataclass
class Estimate:
    """Count-based model of one phase over ``n_cells`` cells and ``n_actions`` actions.

    ``pairs`` are the sampled (cell, action) pairs in increasing order (these become
    the MDP's actions, psi = pairs[:, 0]); ``counts`` an int64 csr (n_pairs x n_cells);
    ``R`` the rounded mean rewards (Fractions); ``n`` samples per pair.
    """

    n_cells: int
    n_actions: int
    pairs: np.ndarray
    counts: sp.csr_array
    R_float: np.ndarray
    n: np.ndarray
    max_denominator: int = 10**6

    @cached_property
    def R(self) -> list:
        """The exact rewards, computed on first use (exploration needs only ``R_float``)."""
        return [Fraction(float(m)).limit_denominator(self.max_denominator) for m in self.R_float]

    def pair_index(self) -> dict:
        return {(int(c), int(a)): i for i, (c, a) in enumerate(self.pairs)}

    def to_mdp(self, state_label=None, action_label=None):
        """The exact catmdp MDP (``MDP.from_counts``)."""
        from catmdp import MDP

        sl = None if state_label is None else [state_label(c) for c in range(self.n_cells)]
        al = None if action_label is None else [action_label(int(c), int(a)) for c, a in self.pairs]
        return MDP.from_counts(self.n_cells, self.pairs[:, 0], self.counts, self.R,
                               state_labels=sl, action_labels=al)


@dataclass(frozen=True)
class Pessimism:
    """The lower bounds of an evaluation model (``estimate``): each mean reward lowered by
    ``reward`` / sqrt(n), and ``stay`` pseudo-samples of "no effect" added to every sampled
    pair (a self-loop with reward 0, the potential-difference reward of no motion): a pair
    seen n times moves as observed with weight n / (n + stay) only, so a rare lucky
    transition is not trusted.  ``stay_phases``: the phases (by name) that get them; None:
    every phase.  ``reward_by``: (phase name, c) pairs whose c replaces ``reward`` there.
    ``transition_by``: (phase name, c) pairs: the solver trusts each pair's T of those phases
    only up to an L1 radius c / sqrt(n) (``catmdp.robust``: the worst distribution on the
    outcomes seen and "no effect"); a phase not named: exact T."""

    reward: float = 0.0
    stay: int = 0
    stay_phases: tuple[str, ...] | None = None
    reward_by: tuple[tuple[str, float], ...] = ()
    transition_by: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not (np.isfinite(self.reward) and self.reward >= 0):
            raise ConfigurationError(f"Pessimism.reward must be a finite number >= 0, got {self.reward!r}")
        if isinstance(self.stay, bool) or not isinstance(self.stay, (int, np.integer)) or self.stay < 0:
            raise ConfigurationError(f"Pessimism.stay must be an integer >= 0, got {self.stay!r}")
        if self.stay_phases is not None and (not isinstance(self.stay_phases, tuple)
                                             or not all(isinstance(p, str) for p in self.stay_phases)):
            raise ConfigurationError(f"Pessimism.stay_phases must be None or a tuple of phase names, "
                                     f"got {self.stay_phases!r}")
        for key in ("reward_by", "transition_by"):
            items = getattr(self, key)
            for item in items:
                if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)
                        and isinstance(item[1], (int, float)) and not isinstance(item[1], bool)
                        and np.isfinite(item[1]) and item[1] >= 0):
                    raise ConfigurationError(f"Pessimism.{key} takes (phase name, c >= 0) pairs, got {item!r}")
            if len({p for p, _ in items}) < len(items):
                raise ConfigurationError(f"Pessimism.{key} names a phase twice: {items!r}")

    def reward_for(self, phase: str) -> float:
        """The c of the phase named ``phase``: its ``reward_by`` entry, else ``reward``."""
        return float(dict(self.reward_by).get(phase, self.reward))

    def transition_for(self, phase: str) -> float:
        """The L1 radius scale c of the phase named ``phase`` (``transition_by``; 0: exact T)."""
        return float(dict(self.transition_by).get(phase, 0.0))

    def stay_for(self, phase: str) -> int:
        """The "no effect" pseudo-samples per pair of the phase named ``phase``."""
        return self.stay if self.stay_phases is None or phase in self.stay_phases else 0


NO_PESSIMISM = Pessimism()


def estimate(cells, actions, next_cells, rewards, n_cells: int, n_actions: int,
             max_denominator: int = 10**6, exclude_cells=(), pessimism: float = 0.0,
             stay: int = 0) -> Estimate:
    """Counts per (cell, action, next cell) and mean rewards.  Samples starting in
    ``exclude_cells`` (terminal cells such as a sub-task's goal) are dropped.
    ``stay`` k > 0 adds k "no effect" samples to each pair (count k on its own cell,
    reward 0: R = n mean / (n + k)); ``pessimism`` c > 0 then lowers each mean reward
    by c / sqrt(n) (a lower confidence bound: rarely tried actions are not trusted; R stays
    a bounded-denominator rational, T exact counts; ``n`` stays the real sample count)."""
    Pessimism(pessimism, stay)  # validates both
    cells = np.asarray(cells, dtype=np.int64)
    actions = np.asarray(actions, dtype=np.int64)
    next_cells = np.asarray(next_cells, dtype=np.int64)
    rewards = np.asarray(rewards, dtype=np.float64)
    keep = ~np.isin(cells, np.asarray(list(exclude_cells), dtype=np.int64))
    cells, actions, next_cells, rewards = cells[keep], actions[keep], next_cells[keep], rewards[keep]
    bad = np.flatnonzero((actions < 0) | (actions >= n_actions))
    if len(bad):  # cells * n_actions + actions would fold it into another pair
        k = int(bad[0])
        raise ConfigurationError(f"{len(bad)} samples have an action outside 0..{n_actions - 1}: the first, action "
                                 f"{int(actions[k])} at cell {int(cells[k])} (samples of another phase setting?)")
    key = cells * n_actions + actions
    uniq, inv = np.unique(key, return_inverse=True)
    inv = inv.ravel()
    pairs = np.stack([uniq // n_actions, uniq % n_actions], axis=1).astype(np.int64)
    n = np.bincount(inv, minlength=len(uniq)).astype(np.int64)
    rows, cols, vals = inv, next_cells, np.ones(len(key), dtype=np.int64)
    if stay:  # k samples of "no effect" per pair: its own cell (no explicit zeros when k = 0)
        rows, cols = np.r_[rows, np.arange(len(uniq))], np.r_[cols, pairs[:, 0]]
        vals = np.r_[vals, np.full(len(uniq), stay, dtype=np.int64)]
    counts = sp.csr_array(sp.coo_array((vals, (rows, cols)), shape=(len(uniq), n_cells)))
    counts.sum_duplicates()
    sums = np.bincount(inv, weights=rewards, minlength=len(uniq))
    mean = sums / np.maximum(n + stay, 1)
    if pessimism:
        mean = mean - pessimism / np.sqrt(np.maximum(n, 1))
    return Estimate(n_cells, n_actions, pairs, counts, mean, n, max_denominator)
