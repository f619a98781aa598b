"""Figures: zig-zag diagrams and their composites, grid-world values and policies,
success-rate curves.

Optional dependencies: matplotlib (every figure; used headless through the Agg canvas,
never pyplot, so no display is needed) and the ``graphviz`` Python package plus the
Graphviz ``dot`` binary (only for ``draw_zigzag(engine="graphviz")``; ``"auto"`` falls
back to matplotlib when either is missing).  ``zigzag_dot`` needs neither.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import networkx as nx
import numpy as np

__all__ = ["ANCHORS_CSV", "draw_zigzag", "load_anchor_curves", "plot_curves", "plot_grid_values",
           "zigzag_dot"]

ANCHORS_CSV = Path(os.environ.get(
    "CATMDP_ANCHORS",
    Path(__file__).resolve().parents[2] / "shared" / "anchors" / "composex_eval_curves.csv"))
"""The authors' published evaluation curves: ``../shared/anchors`` beside the repository,
or the file named by the environment variable CATMDP_ANCHORS (columns run, seed_run, env_step,
success_rate, and optionally episodes)."""

_PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf"]


def _colour(i: int) -> str:
    return _PALETTE[i % len(_PALETTE)]


def _figure(figsize):
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - exercised only without matplotlib
        raise ImportError("catmdp.plot needs matplotlib (pip install matplotlib)") from exc
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> None:
    if path is not None:
        fig.savefig(os.fspath(path), dpi=110, bbox_inches="tight")


# ================================================================ zig-zags


def _origins(zigzag) -> tuple:
    """(C, origin) with origin[c] = sorted components whose leg reaches apex state c."""
    C = zigzag.composite()
    origin: list[list[int]] = [[] for _ in range(C.apex.n_states)]
    for i, leg in enumerate(C.legs):
        for c in np.unique(leg.f):
            origin[int(c)].append(i)
    return C, origin


def _state_graph(M) -> nx.DiGraph:
    G = nx.DiGraph()
    G.add_nodes_from(range(M.n_states))
    rows = np.repeat(M.psi, np.diff(M.T.indptr))
    for s, t in set(zip(rows.tolist(), M.T.indices.tolist(), strict=True)):
        if s != t:
            G.add_edge(s, t)
    return G


def _grid_coord(label):
    """(row, col) from a label that is, or ends in, a pair of ints (colimit labels are
    (object key, label) pairs), else None."""
    for _ in range(8):
        if (isinstance(label, tuple) and len(label) == 2
                and all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in label)):
            return int(label[0]), int(label[1])
        if isinstance(label, tuple) and len(label) >= 1:
            label = label[-1]
        else:
            return None
    return None


def _positions(M, G) -> dict:
    if M.state_labels is not None:
        coords = [_grid_coord(lab) for lab in M.state_labels]
        if all(c is not None for c in coords) and len(set(coords)) == len(coords):
            return {s: (c[1], -c[0]) for s, c in enumerate(coords)}
    if M.n_states == 0:
        return {}
    return nx.spring_layout(G, seed=0, iterations=50 if M.n_states <= 500 else 15)


def _name(M, s: int) -> str:
    if M.state_labels is None:
        return str(s)
    lab = M.state_labels[s]
    if isinstance(lab, tuple) and len(lab) == 2 and isinstance(lab[0], tuple):
        lab = lab[1]  # drop the colimit's object key
    return str(lab)


def zigzag_dot(zigzag) -> str:
    """Graphviz DOT source of the diagram (cluster ``diagram``) and of the composite's
    state graph (cluster ``composite``, each state filled with the colour of the
    component it comes from; glued states, reached from several components, are
    striped with all their colours)."""
    lines = ["digraph zigzag {", '  rankdir=LR; node [fontname="Helvetica"];',
             '  subgraph cluster_diagram { label="zig-zag diagram";']
    for i, M in enumerate(zigzag.components):
        lines.append(f'    M{i} [shape=box, style=filled, fillcolor="{_colour(i)}", '
                     f'label="M{i}\\n{M.n_states} states, {M.n_actions} actions"];')
    for i, (left, right) in enumerate(zigzag.interfaces):
        N = left.source
        lines.append(f'    N{i} [shape=box, style=dashed, label="N{i}\\n{N.n_states} states, '
                     f'{N.n_actions} actions"];')
        lines.append(f'    N{i} -> M{i} [label="{left.kind()}"];')
        lines.append(f'    N{i} -> M{i + 1} [label="{right.kind()}"];')
    lines.append("  }")
    C, origin = _origins(zigzag)
    A = C.apex
    lines.append(f'  subgraph cluster_composite {{ label="composite C ({A.n_states} states)";')
    for s in range(A.n_states):
        cols = ":".join(_colour(i) for i in origin[s]) or "white"
        style = "striped" if len(origin[s]) > 1 else "filled"
        lab = _name(A, s).replace('"', "'")
        lines.append(f'    c{s} [shape=box, style="{style}", fillcolor="{cols}", label="{lab}"];')
    for s, t in _state_graph(A).edges:
        lines.append(f"    c{s} -> c{t};")
    lines += ["  }", "}"]
    return "\n".join(lines) + "\n"


def _graphviz_available() -> bool:
    try:
        import graphviz  # noqa: F401
    except ImportError:
        return False
    return shutil.which("dot") is not None


def draw_zigzag(zigzag, path, engine: str = "auto", figsize=None):
    """Draw a ``ZigZag`` and its composite to ``path`` (format from the suffix: png, svg, pdf).

    Top: the diagram M_0 <- N_0 -> M_1 <- ... (boxes with sizes, arrows labelled
    ``full``/``subprocess``/``morphism``).  Bottom: the composite's state graph (s -> s'
    when an action at s can reach s'), each state coloured by the component M_i whose
    leg ``composite().legs[i].f`` reaches it; glued states (reached from several
    components, i.e. the interfaces) get a thick black outline.  Grid-world labels
    ((row, col), possibly inside colimit labels) are laid out on the grid, others by
    a seeded spring layout.

    ``engine``: ``"graphviz"`` (needs the ``graphviz`` package and the ``dot`` binary;
    renders ``zigzag_dot``), ``"matplotlib"``, or ``"auto"`` (graphviz when available).
    Returns the engine used.
    """
    if engine not in ("auto", "graphviz", "matplotlib"):
        raise ValueError(f"engine must be 'auto', 'graphviz' or 'matplotlib', got {engine!r}")
    if engine == "graphviz" and not _graphviz_available():
        raise RuntimeError("engine='graphviz' needs the graphviz Python package and the Graphviz "
                           "'dot' binary on PATH; use engine='matplotlib' or 'auto'")
    if engine == "graphviz" or (engine == "auto" and _graphviz_available()):
        import graphviz

        fmt = Path(path).suffix.lstrip(".") or "png"
        data = graphviz.Source(zigzag_dot(zigzag)).pipe(format=fmt)
        Path(path).write_bytes(data)
        return "graphviz"
    _draw_zigzag_mpl(zigzag, path, figsize)
    return "matplotlib"


def _draw_zigzag_mpl(zigzag, path, figsize):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n = len(zigzag.components)
    C, origin = _origins(zigzag)
    A = C.apex
    fig = _figure(figsize or (max(6.0, 2.2 * n + 2), 7.0))
    ax_d, ax_c = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1, 3]})
    # --- diagram
    pos = {("M", i): (2.0 * i, 1.0) for i in range(n)}
    pos.update({("N", i): (2.0 * i + 1.0, 0.0) for i in range(n - 1)})
    for i, M in enumerate(zigzag.components):
        x, y = pos[("M", i)]
        ax_d.text(x, y, f"$M_{{{i}}}$\n{M.n_states} s, {M.n_actions} a", ha="center", va="center",
                  fontsize=9, bbox=dict(boxstyle="round", fc=_colour(i), alpha=0.55))
    for i, (left, right) in enumerate(zigzag.interfaces):
        x, y = pos[("N", i)]
        N = left.source
        ax_d.text(x, y, f"$N_{{{i}}}$\n{N.n_states} s, {N.n_actions} a", ha="center", va="center",
                  fontsize=9, bbox=dict(boxstyle="round", fc="white", ls="--"))
        for tgt, m in ((("M", i), left), (("M", i + 1), right)):
            tx, ty = pos[tgt]
            ax_d.annotate("", xy=(tx + 0.6 * (x - tx) * 0.35, ty - 0.22), xytext=(x, y + 0.22),
                          arrowprops=dict(arrowstyle="->", lw=1.2))
            ax_d.text((x + tx) / 2, (y + ty) / 2, m.kind(), fontsize=7, ha="center",
                      color="0.25", rotation=0)
    ax_d.set_xlim(-0.9, 2.0 * (n - 1) + 0.9)
    ax_d.set_ylim(-0.6, 1.6)
    ax_d.axis("off")
    ax_d.set_title("zig-zag diagram")
    # --- composite
    G = _state_graph(A)
    P = _positions(A, G)
    big = A.n_states > 400
    if not big and G.number_of_edges():
        nx.draw_networkx_edges(G, P, ax=ax_c, arrows=True, arrowsize=6, width=0.6,
                               edge_color="0.6", node_size=120)
    colours = [_colour(o[0]) if o else "white" for o in origin]
    glued = [s for s in range(A.n_states) if len(origin[s]) > 1]
    if A.n_states:
        xy = np.array([P[s] for s in range(A.n_states)], dtype=float)
        size = 120 if not big else 12
        ax_c.scatter(xy[:, 0], xy[:, 1], c=colours, s=size, edgecolors="0.3", linewidths=0.5, zorder=3)
        if glued:
            ax_c.scatter(xy[glued, 0], xy[glued, 1], facecolors="none", edgecolors="black",
                         s=size * 2.2, linewidths=2.0, zorder=4)
        if A.n_states <= 60:
            for s in range(A.n_states):
                ax_c.annotate(_name(A, s), xy[s], fontsize=6, ha="center", va="bottom",
                              xytext=(0, 6), textcoords="offset points")
    handles = [Patch(color=_colour(i), label=f"from $M_{{{i}}}$") for i in range(n)]
    if glued:
        handles.append(Line2D([], [], marker="o", ls="", mfc="none", mec="black", mew=2,
                              label="glued (several $M_i$)"))
    ax_c.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    ax_c.set_title(f"composite: {A.n_states} states, {A.n_actions} actions")
    ax_c.set_aspect("equal" if A.state_labels is not None and all(
        _grid_coord(lab) is not None for lab in A.state_labels) else "auto")
    ax_c.axis("off")
    _save(fig, path)
    return fig


# ============================================================ grid values

_DIRECTIONS = {
    "LEFT": (0, -1), "RIGHT": (0, 1), "UP": (-1, 0), "DOWN": (1, 0),
    "W": (0, -1), "E": (0, 1), "N": (-1, 0), "S": (1, 0),
    "WEST": (0, -1), "EAST": (0, 1), "NORTH": (-1, 0), "SOUTH": (1, 0),
}
FROZENLAKE_DIRECTIONS = ("LEFT", "DOWN", "RIGHT", "UP")
"""Default meaning of integer actions in ``plot_grid_values`` (gymnasium FrozenLake order)."""


def _arrow(a, action_directions):
    """(drow, dcol) for one cell's policy entry, or None (no arrow), or a str (text)."""
    if a is None:
        return None
    if isinstance(a, (int, np.integer)) and not isinstance(a, bool):
        if a < 0:
            return None
        if a >= len(action_directions):
            raise ValueError(f"action {a} has no direction (action_directions has "
                             f"{len(action_directions)} entries)")
        a = action_directions[a]
        if a is None:
            return None
    if isinstance(a, str):
        return _DIRECTIONS.get(a.upper(), a)
    if isinstance(a, (tuple, list, np.ndarray)) and len(a) == 2:
        return float(a[0]), float(a[1])
    raise ValueError(f"cannot turn policy entry {a!r} into an arrow")


def plot_grid_values(values, shape, policy_arrows=None, path=None, *, title=None,
                     action_directions: Sequence = FROZENLAKE_DIRECTIONS, annotate: bool | None = None,
                     cmap: str = "viridis", figsize=None):
    """Heat map of state values on a grid, with optional policy arrows.

    ``values``: ``prod(shape)`` numbers in row-major order (state r * cols + c), or an
    array of that shape; NaN cells are left blank (walls).  An MDP from
    ``from_gymnasium`` has one extra state (the terminal sink): pass ``values[:-1]``.
    ``policy_arrows``: one entry per cell: an int action (mapped through
    ``action_directions``, default FrozenLake's LEFT, DOWN, RIGHT, UP; -1 = none), a
    direction name (LEFT/RIGHT/UP/DOWN, N/S/E/W, NORTH/...), a (drow, dcol) pair, None,
    or another string (written in the cell, e.g. "PICKUP").
    ``annotate``: write each value in its cell (default: grids up to 12 x 12).
    Saves to ``path`` if given; returns the matplotlib Figure.
    """
    shape = tuple(int(x) for x in shape)
    if len(shape) != 2 or min(shape) <= 0:
        raise ValueError(f"shape must be (rows, cols) with positive entries, got {shape}")
    V = np.asarray(values, dtype=float)
    if V.size != shape[0] * shape[1]:
        raise ValueError(f"{V.size} values for a {shape[0]} x {shape[1]} grid ({shape[0] * shape[1]} cells)"
                         "; for a from_gymnasium MDP drop the terminal sink: values[:-1]")
    V = V.reshape(shape)
    rows, cols = shape
    if annotate is None:
        annotate = rows <= 12 and cols <= 12
    fig = _figure(figsize or (max(3.0, 0.6 * cols + 1.5), max(3.0, 0.6 * rows + 0.5)))
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(np.ma.masked_invalid(V), cmap=cmap, origin="upper")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="value")
    finite = V[np.isfinite(V)]
    mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    if annotate:
        for r in range(rows):
            for c in range(cols):
                if np.isfinite(V[r, c]):
                    ax.text(c, r + 0.32, f"{V[r, c]:.2f}", ha="center", va="center", fontsize=6,
                            color="white" if V[r, c] < mid else "black")
    if policy_arrows is not None:
        pol = list(policy_arrows) if not isinstance(policy_arrows, np.ndarray) else (
            list(policy_arrows.reshape(rows * cols, *policy_arrows.shape[2:])) if policy_arrows.ndim >= 2
            and policy_arrows.shape[:2] == shape else list(policy_arrows))
        if len(pol) != rows * cols:
            raise ValueError(f"{len(pol)} policy entries for {rows * cols} cells")
        X, Y, U, W = [], [], [], []
        for k, a in enumerate(pol):
            d = _arrow(a.item() if isinstance(a, np.generic) else a, action_directions)
            r, c = divmod(k, cols)
            if d is None:
                continue
            if isinstance(d, str):
                ax.text(c, r - 0.1, d, ha="center", va="center", fontsize=5, color="red")
                continue
            norm = math.hypot(*d) or 1.0
            X.append(c)
            Y.append(r - 0.08)
            U.append(d[1] / norm)
            W.append(-d[0] / norm)  # quiver's y points up; rows grow downwards
        if X:
            ax.quiver(X, Y, U, W, color="red", scale=cols * 2.2, width=0.006, pivot="middle")
    ax.set_xticks(range(cols))
    ax.set_yticks(range(rows))
    ax.tick_params(labelsize=6)
    if title:
        ax.set_title(title)
    _save(fig, path)
    return fig


# ================================================================= curves


def load_anchor_curves(path=ANCHORS_CSV, runs: Sequence[str] | None = None) -> dict:
    """The authors' curves: {run: (env_steps, mean success rate, n_seeds, counts)}, the
    mean over seeds (``seed_run``) of ``success_rate`` at each ``env_step`` (5 seeds per run
    in the shipped file; a step reached by fewer seeds averages those present, and n_seeds
    says how many); counts = (successful, all) evaluation episodes per step summed over
    those seeds, shape (steps, 2), from the optional ``episodes`` column (None without it)."""
    acc: dict[str, dict[float, list[tuple[float, float]]]] = {}
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            need = {"run", "seed_run", "env_step", "success_rate"}
            if reader.fieldnames is None or not need <= set(reader.fieldnames):
                raise ValueError(f"{path}: needs columns {sorted(need)}, has {reader.fieldnames}")
            counted = "episodes" in reader.fieldnames
            for row in reader:
                if runs is not None and row["run"] not in runs:
                    continue
                acc.setdefault(row["run"], {}).setdefault(float(row["env_step"]), []).append(
                    (float(row["success_rate"]), float(row["episodes"]) if counted else np.nan))
    except OSError as exc:
        raise FileNotFoundError(f"cannot read anchor curves {path}: {exc}") from exc
    out = {}
    for run, by_step in acc.items():
        steps = np.array(sorted(by_step))
        got = [np.array(by_step[s]) for s in steps]
        counts = np.rint([[g[:, 0] @ g[:, 1], g[:, 1].sum()] for g in got]).astype(np.int64) if counted else None
        out[run] = (steps, np.array([g[:, 0].mean() for g in got]), np.array([len(g) for g in got]), counts)
    return out


def _curve(value):
    """(x, mean, std or None) from (x, y) or a list of per-seed (x, y)."""
    if isinstance(value, Mapping):
        value = (value["x"], value["y"])
    if isinstance(value, (tuple, list)) and len(value) == 2:
        try:
            x, y = np.asarray(value[0], dtype=float), np.asarray(value[1], dtype=float)
        except (TypeError, ValueError):
            x = y = None
        if x is not None and x.ndim == 1 and y.ndim == 1:
            if x.shape != y.shape:
                raise ValueError(f"curve has {x.size} x values and {y.size} y values")
            return x, y, None
    seeds = [(np.asarray(x, float), np.asarray(y, float)) for x, y in value]
    x0 = seeds[0][0]
    ys = np.array([y if len(x) == len(x0) and np.allclose(x, x0) else np.interp(x0, x, y) for x, y in seeds])
    return x0, ys.mean(axis=0), ys.std(axis=0)


def plot_curves(curves, path=None, anchors=None, *, anchor_runs: Sequence[str] | None = None,
                title: str | None = None, xlabel: str = "environment steps", ylabel: str = "success rate",
                figsize=(7.0, 4.5)):
    """Success-rate curves (x = steps, y = success rate) and the authors' curves on one axes.

    ``curves``: {name: (steps, success)} or {name: [(steps, success) per seed]} (drawn
    as the mean with a +-1 std band).  ``anchors``: None (none), True (``ANCHORS_CSV``),
    a CSV path, or {run: (steps, success)}; each anchor run is drawn dashed as the mean
    over its seeds, in the colour of the curve with the same name if there is one.
    ``anchor_runs`` restricts which runs are drawn.  Saves to ``path`` if given;
    returns the Figure.
    """
    fig = _figure(figsize)
    ax = fig.add_subplot(1, 1, 1)
    names = list(curves)
    colour_of = {name: _colour(i) for i, name in enumerate(names)}
    for name in names:
        x, y, sd = _curve(curves[name])
        ax.plot(x, y, color=colour_of[name], lw=1.8, label=str(name))
        if sd is not None:
            ax.fill_between(x, np.clip(y - sd, 0, 1), np.clip(y + sd, 0, 1), color=colour_of[name], alpha=0.2)
    if anchors is not None and anchors is not False:
        if anchors is True:
            anchors = ANCHORS_CSV
        if isinstance(anchors, (str, os.PathLike)):
            anc = {k: (v[0], v[1]) for k, v in load_anchor_curves(anchors, anchor_runs).items()}
            label = "authors (5-seed mean)"
        else:
            anc = {k: _curve(v)[:2] for k, v in anchors.items()
                   if anchor_runs is None or k in anchor_runs}
            label = "authors"
        k = len(names)
        for run in sorted(anc):
            if run not in colour_of:
                colour_of[run] = _colour(k)
                k += 1
            x, y = anc[run]
            ax.plot(x, y, color=colour_of[run], lw=1.2, ls="--", label=f"{run} [{label}]")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title)
    _save(fig, path)
    return fig
