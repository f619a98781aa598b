"""Sampling, closed-loop evaluation and the learning-curve study (one seed per call).

Per seed: episodes of model-based exploration (greedy on the current count model,
epsilon-random, untried actions valued by a prior: for reach a nominal displacement
model, for lift optimism R-max), each episode stored on disk as soon as it ends; at
every checkpoint (``eval_every`` simulator steps) the exact models are rebuilt from
all samples, composed (``catmdp.ZigZag``), solved, and the stitched policy is run
closed-loop for ``eval_episodes`` episodes on fixed held-out placements.

Sample accounting: ``train_steps`` = simulator control steps used to build models
(the x-axis of the curve); resets and evaluation steps are counted separately.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from catmdp.errors import ConfigurationError

from .discretize import LiftDiscretizer, ReachDiscretizer
from .model import build_models, estimates, solve
from .samples import EpisodeSamples, SampleStore, atomic_write_bytes

__all__ = ["Explorer", "StudyConfig", "evaluate", "run_episode", "run_seed", "CURVE_FIELDS"]

CURVE_FIELDS = ("seed", "train_steps", "episodes", "resets", "success_rate", "eval_episodes",
                "eval_steps", "fallback_steps", "reach_states_modelled", "lift_states_modelled",
                "build_s", "wall_s", "outcomes")


EVAL_ONLY = ("eval_every", "eval_episodes", "solve_mode", "pessimism")
"""StudyConfig fields that do not influence sampling (samples may be shared across them)."""


@dataclass(frozen=True)
class StudyConfig:
    reach: ReachDiscretizer = field(default_factory=ReachDiscretizer)
    lift: LiftDiscretizer = field(default_factory=LiftDiscretizer)
    gamma: float = 0.95
    epsilon: float = 0.1
    reach_horizon: int = 60
    lift_horizon: int = 25
    eval_every: int = 1000
    eval_episodes: int = 20
    max_denominator: int = 10**6
    reward_mode: str = "sample"
    """``sample`` (mean observed reward) or ``potential`` (cell-resolution potential
    differences: no positive-reward cycles); see ``model.estimates``."""
    pessimism: float = 0.0
    """Evaluation models only: mean rewards lowered by pessimism / sqrt(n) (see
    ``samples.estimate``); exploration is unaffected, so samples are shared."""
    solve_mode: str = "composite"
    """``composite`` (value iteration on the glued MDP) or ``stitched`` (Theorem 3)."""
    xy_abort: float = 0.03
    """Lift phase ends (failure) when the hand-cube xy distance exceeds this (m)."""


# --------------------------------------------------------------- exploration
def explore_q(est, prior, terminal, gamma: float, iters: int = 300, V0=None, blocked=None) -> np.ndarray:
    """Q over all (cell, action) by value iteration on the empirical model of ``est``, the
    ``prior`` standing in for unsampled pairs: ``("optimistic", v)`` (R-max: worth v) or
    ``("nominal", next_cell, reward)`` (arrays n_cells x n_actions, one step then the
    values); terminal cells are worth 0.  From V0 (a previous episode's values: warm start,
    the same fixed point) or zeros; stops when a sweep changes V by < 1e-6 (float, internal:
    exploration and the evaluation fallback, never a reported value).  ``blocked``: a
    (cell, action) mask of pairs the phase never executes as chosen (``LiftPhase.hold_grip``),
    worth -inf: their optimism never resolves, since their samples are recorded as another pair."""
    nC, nA = est.n_cells, est.n_actions
    if len(est.pairs):
        rows = est.pairs[:, 0] * nA + est.pairs[:, 1]
        P = sp.csr_array(est.counts.astype(np.float64) / np.maximum(est.counts.sum(axis=1), 1)[:, None])
    else:
        rows = np.zeros(0, np.int64)
    term = np.zeros(nC, dtype=bool)
    term[list(terminal)] = True
    V = np.zeros(nC) if V0 is None else np.where(term, 0.0, V0)
    Q = np.empty((nC, nA))
    for _ in range(iters):
        Q[:] = prior[2] + gamma * V[prior[1]] if prior[0] == "nominal" else prior[1]
        if len(rows):
            Q.ravel()[rows] = est.R_float + gamma * (P @ V)
        if blocked is not None:
            Q[blocked] = -np.inf
        V2 = Q.max(axis=1)
        V2[term] = 0.0
        if np.max(np.abs(V2 - V)) < 1e-6:
            break
        V = V2
    return Q


def reach_prior(r: ReachDiscretizer):
    """The reach prior of ``explore_q``: the offset moves by ``nominal_gain`` x command from
    the cell's centre (speed ``nominal_speed`` x the command's size; the yaw error the cell's),
    distance reward plus the task reward on entering the goal cell."""
    full = r.grid.center(np.arange(r.n_cells))
    centers = full[:, :3]
    moves = np.asarray(r.moves, dtype=np.float64)
    nxt = centers[:, None, :] + r.nominal_gain * moves[None, :, :]  # (cell, action, xyz)
    x = nxt.reshape(-1, 3)
    if r.speed_edges:
        speed = np.broadcast_to(r.nominal_speed * np.abs(moves).max(axis=1), nxt.shape[:2]).reshape(-1, 1)
        x = np.hstack([x, speed])
    if r.yaw_edges:
        x = np.hstack([x, np.repeat(full[:, -1], len(moves))[:, None]])
    c2 = r.state_cells(x).reshape(nxt.shape[:2])
    rew = (np.linalg.norm(centers, axis=1)[:, None] - np.linalg.norm(nxt, axis=2)
           + r.task_reward * (c2 == r.goal_cell))
    return ("nominal", c2, rew)


class Explorer:
    """Greedy-in-the-model exploration policy for both phases (``explore_q``): unsampled
    reach pairs the nominal prior (``reach_prior``), unsampled lift pairs the optimistic
    value ``v_max``.  Used for exploration and as the evaluation fallback where the exact
    model has no action at a cell (counted and reported)."""

    def __init__(self, data: EpisodeSamples, cfg: StudyConfig):
        self.cfg = cfg
        er, el = estimates(data, cfg.reach, cfg.lift, cfg.max_denominator, cfg.reward_mode)
        self.q_reach = explore_q(er, reach_prior(cfg.reach), [cfg.reach.goal_cell], cfg.gamma)
        v_max = cfg.lift.task_reward + 0.1
        self.q_lift = explore_q(el, ("optimistic", v_max), list(cfg.lift.success_cells()), cfg.gamma)

    def act(self, phase: int, cell: int, rng, epsilon: float | None = None) -> int:
        q = (self.q_reach if phase == 0 else self.q_lift)[cell]
        eps = self.cfg.epsilon if epsilon is None else epsilon
        if rng is not None and rng.random() < eps:
            return int(rng.integers(len(q)))
        best = np.flatnonzero(q >= q.max() - 1e-12)
        return int(best[0]) if rng is None else int(rng.choice(best))


# ----------------------------------------------------------------- episodes
def run_episode(env, cfg: StudyConfig, choose, episode_seed, record: bool = True):
    """One Lift episode (``tasks.run_task_episode`` over reach then lift, with ``cfg``'s
    discretizers, horizons and xy abort): act (``choose(phase, cell) -> action``) until
    robosuite's success, a phase horizon, or the lift-phase xy abort.
    Returns (samples, success, steps, reason)."""
    from .tasks import LiftPhase, ReachPhase, run_task_episode

    phases = (ReachPhase(cfg.reach, horizon=cfg.reach_horizon),
              LiftPhase(cfg.lift, horizon=cfg.lift_horizon, xy_abort=cfg.xy_abort, last=True))
    s, success, steps, reason = run_task_episode(env, phases, choose, episode_seed, record)
    return (EpisodeSamples(s.F, s.F2, s.phase, s.action, s.success), success, steps,
            "lift_xy_abort" if reason == "lift_abort" else reason)


def evaluate(env, cfg: StudyConfig, data: EpisodeSamples, seed: int, n_episodes: int | None = None):
    """Build, check, compose and solve the models from ``data``; run the stitched policy
    closed-loop on ``n_episodes`` held-out placements.  Returns a dict of measurements."""
    t0 = time.time()
    models = build_models(data, cfg.reach, cfg.lift, cfg.max_denominator, reward_mode=cfg.reward_mode,
                          pessimism=cfg.pessimism)
    models.check()
    table = solve(models, cfg.gamma, mode=cfg.solve_mode)
    fallback = Explorer(data, cfg)
    build_s = time.time() - t0
    n_fb = [0]

    def choose(phase, cell):
        a = (table.reach if phase == 0 else table.lift)[cell]
        if a < 0:
            n_fb[0] += 1
            return fallback.act(phase, cell, None, 0.0)
        return a

    n = cfg.eval_episodes if n_episodes is None else n_episodes
    wins, steps = 0, 0
    reasons: dict[str, int] = {}
    for k in range(n):
        _, ok, st, why = run_episode(env, cfg, choose, [seed, 1_000_000 + k], record=False)
        wins += int(ok)
        steps += st
        reasons[why] = reasons.get(why, 0) + 1
    return {"success_rate": wins / max(n, 1), "eval_episodes": n, "eval_steps": steps,
            "fallback_steps": n_fb[0], "reach_states_modelled": int(len(np.unique(models.est_reach.pairs[:, 0]))),
            "lift_states_modelled": int(len(np.unique(models.est_lift.pairs[:, 0]))),
            "build_s": round(build_s, 3), "solver": table.solver,
            "outcomes": ";".join(f"{k}={v}" for k, v in sorted(reasons.items()))}


def _progress(total, desc):
    try:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit="step", leave=False)
    except ImportError:
        return None


def run_seed(seed: int, steps: int, out_dir, cfg: StudyConfig = StudyConfig(), progress: bool = True,
             env=None) -> list[dict]:
    """Run (or resume) one seed's study up to ``steps`` training steps; returns curve rows.

    Layout: ``out_dir/seed_<k>/samples/ep_*.npz`` (samples), ``.../curve.csv`` (one row
    per checkpoint, rewritten atomically; ``curve_stitched.csv`` for ``solve_mode=
    "stitched"``: the samples do not depend on the solve mode and are shared).  A killed run resumes from the stored
    episodes; evaluation checkpoints already in curve.csv are not recomputed."""
    from .env import EnvConfig, LiftEnv

    root = Path(out_dir) / f"seed_{seed}"
    store = SampleStore(root / "samples")
    cfg_d = json.loads(json.dumps(asdict(cfg), default=list))
    meta: dict = {"seed": seed, "config": {k: v for k, v in cfg_d.items() if k not in EVAL_ONLY}}
    old = store.read_meta()
    if old is not None:
        oc = old.get("config", {})
        bad = sorted(k for k in set(oc) & set(meta["config"]) if not _compatible(oc[k], meta["config"][k]))
        bad += sorted(k for k in set(meta["config"]) - set(oc)
                      if k in LEGACY and meta["config"][k] != LEGACY[k])
        if bad or old.get("seed") != seed:
            raise ConfigurationError(f"{root}: stored samples were made with another configuration ({bad})")
    store.write_meta(meta)
    own_env = env is None
    if own_env:
        env = LiftEnv(EnvConfig(env_seed=seed))
    eps = _load_episodes(store)
    curve_path = root / f"curve{curve_suffix(cfg)}.csv"
    rows = _read_curve(curve_path)
    done = {int(r["train_steps"]) for r in rows}
    targets = list(range(cfg.eval_every, steps, cfg.eval_every)) + [steps]
    t_start = time.time()
    bar = _progress(steps, f"seed {seed}") if progress else None
    cum = np.cumsum([len(e) for e in eps]).tolist()
    if bar is not None:
        bar.update(min(cum[-1] if cum else 0, steps))
    try:
        while True:
            # evaluate every checkpoint the stored episodes cover: at the first episode
            # boundary with at least that many training steps (prefix of the data)
            for c in targets:
                j = next((i for i, v in enumerate(cum) if v >= c), None)
                if j is None or cum[j] in done:
                    continue
                data = EpisodeSamples.concat(eps[: j + 1])
                res = evaluate(env, cfg, data, seed)
                res.pop("solver", None)
                rows.append({"seed": seed, "train_steps": cum[j], "episodes": j + 1, "resets": j + 1,
                             **res, "wall_s": round(time.time() - t_start, 1)})
                done.add(cum[j])
                _write_curve(curve_path, rows)
            n = cum[-1] if cum else 0
            if n >= steps:
                break
            n_ep = len(eps)
            explorer = Explorer(EpisodeSamples.concat(eps), cfg)
            rng = np.random.default_rng([seed, n_ep])
            ep, _, st, _ = run_episode(env, cfg, lambda p, c, x=explorer, r=rng: x.act(p, c, r), [seed, n_ep])
            store.write(n_ep, ep, resets=1)
            eps.append(ep)
            cum.append(n + len(ep))
            if bar is not None:
                bar.update(min(st, max(0, steps - n)))
    finally:
        if bar is not None:
            bar.close()
        if own_env:
            env.close()
    return sorted(rows, key=lambda r: int(r["train_steps"]))


LEGACY = {"speed_edges": [], "yaw_edges": [], "include_stay": False, "nominal_speed": 0.2, "xy_hold_gain": 0.0,
          "reward_mode": "sample"}
"""Values of configuration fields added after samples were first stored: a stored
``meta.json`` without the field was sampled with this value."""


def curve_suffix(cfg: StudyConfig) -> str:
    """File-name suffix of the evaluation variant: '' for the default (composite, no
    pessimism), e.g. '_stitched', '_p0.05', '_stitched_p0.05'."""
    sfx = "" if cfg.solve_mode == "composite" else f"_{cfg.solve_mode}"
    return sfx + ("" if not cfg.pessimism else f"_p{cfg.pessimism:g}")


def _compatible(old, new) -> bool:
    """Equal; a field missing from the stored (old) configuration counts as its
    ``LEGACY`` value (fields unknown there are ignored)."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in set(old) | set(new):
            if k in old and k in new:
                if not _compatible(old[k], new[k]):
                    return False
            elif k in new and k in LEGACY and new[k] != LEGACY[k]:
                return False
        return True
    return old == new


def _load_episodes(store: SampleStore) -> list[EpisodeSamples]:
    """Stored episodes 0, 1, ... up to the first gap."""
    out = []
    for k, ep in enumerate(store.episodes()):
        if ep != k:
            break
        out.append(store.read(ep)[0])
    return out


def _read_curve(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return [dict(r) for r in csv.DictReader(fh)]


def _write_curve(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CURVE_FIELDS), extrasaction="ignore")
    w.writeheader()
    for r in sorted(rows, key=lambda r: int(r["train_steps"])):
        w.writerow(r)
    atomic_write_bytes(path, buf.getvalue().encode())
