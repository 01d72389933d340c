"""Figures as the GenRL paper draws them (section 6 and the appendix).

    plot_trajectories(instances, rollouts, train, out_path, title=None) -> Figure
    plot_success(results, threshold, out_path, title=None)             -> Figure
    plot_training_curves(metrics, out_path, title=None)                -> Figure

Trajectories (paper, section 6: "We show selected trajectories produced by
trained policies for task instances in T (in blue) and Unseen (in red)";
"successful task instances by solid lines containing a dot, unsuccessful
ones as dotted lines with a cross"):

* spatial environments (every predicate reads the position: Car2D, the
  two-link arm) get one plane with the geometry of every instance drawn once:
  ``avoid(...)`` regions shaded as obstacles, ``reach``/``inside`` regions as
  circles and boxes (the tower blocks of the arm tasks are ``inside`` boxes),
  each instance's initial distribution, and for ``arm2link`` the base and the
  reachable annulus ``|l1 - l2| <= r <= l1 + l2`` with the arm in its first
  instance's start pose. A region every instance shares is grey; a region
  that moves with the instance is drawn in its instance's colour.
* classic-control environments (predicates on the pole angle, the pendulum
  angle, the acrobot's tip height) get one small panel per instance with the
  quantity over time and the tolerance band of the predicate.

``rollouts`` maps an instance index to its sampled rollouts: a
:class:`Trajectories` (or a ``(values, success)`` pair), ``values`` of shape
``(R, T + 1, 2)`` (positions) or ``(R, T + 1)`` (a scalar quantity) and
``success`` ``(R,)`` booleans. :func:`sample_trajectories` makes them from a
policy generator (``spectrl_dsl.generator``).

Success bars: one bar per instance, its success probability, the threshold
line (the paper's delta = 0.9: success iff probability > delta). Training
curves: reward (and success, when recorded) per ARS iteration, one line per
edge, a column per phase (the base policy, then the kappa coefficients, or what
the artifact's method learned instead: ``genrl-ir``'s refinement on every
training instance with the kappa template off, a baseline's one policy); the
input format is :class:`CurvePoint` records per edge, and
:func:`curves_from_manifest` reads them from an artifact's manifest.

matplotlib is imported only when a figure is drawn (``Figure`` objects with
the Agg canvas, never pyplot's global state); every function saves the
figure to ``out_path`` (when given) and returns it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spectrl_dsl import catalog
from spectrl_dsl.learn.methods import REGISTRY   # the method registry imports nothing
from spectrl_dsl.values import AndP, Atom, Ball, Box, Normal, OrP, TrueP, Uniform

__all__ = [
    "TRAIN_COLOR",
    "UNSEEN_COLOR",
    "PlotError",
    "Trajectories",
    "CurvePoint",
    "PHASE_TITLES",
    "scene_atoms",
    "plot_trajectories",
    "plot_success",
    "plot_training_curves",
    "curves_from_manifest",
    "sample_trajectories",
]

#: The paper's colours: training instances blue, unseen instances red.
TRAIN_COLOR = "#1f4fd1"
UNSEEN_COLOR = "#d62728"
_SHARED_EDGE = "#555555"
_SHARED_FILL = "#bdbdbd"
_OBSTACLE_FILL = "#9ecae1"  # the paper's Choice figure: obstacles in light blue
_OBSTACLE_EDGE = "#3182bd"
_DPI = 150


class PlotError(ValueError):
    """Input a figure cannot be drawn from; the message says what is wrong."""


@dataclass(frozen=True)
class Trajectories:
    """Sampled rollouts of one instance: ``values`` (R, T + 1, 2) positions or
    (R, T + 1) of a scalar ``quantity``; ``success`` (R,) booleans."""

    values: np.ndarray
    success: np.ndarray
    quantity: str = "position"
    ends: np.ndarray | None = None  # (R,) last state index to draw (default: all)

    @classmethod
    def coerce(cls, index: int, data) -> "Trajectories":
        if isinstance(data, Trajectories):
            out = data
        elif isinstance(data, Sequence) and len(data) == 2:
            out = cls(np.asarray(data[0], dtype=float), np.asarray(data[1], dtype=bool))
        else:
            raise PlotError(f"rollouts of instance {index}: expected Trajectories or a "
                            f"(values, success) pair, got {type(data).__name__}")
        values = np.asarray(out.values, dtype=float)
        success = np.asarray(out.success, dtype=bool).reshape(-1)
        if values.ndim not in (2, 3) or (values.ndim == 3 and values.shape[2] != 2):
            raise PlotError(f"rollouts of instance {index}: values of shape {values.shape}; "
                            f"expected (R, T + 1, 2) positions or (R, T + 1)")
        if values.shape[0] != success.shape[0]:
            raise PlotError(f"rollouts of instance {index}: {values.shape[0]} rollouts but "
                            f"{success.shape[0]} success flags")
        ends = None
        if out.ends is not None:
            ends = np.clip(np.asarray(out.ends, dtype=int).reshape(-1), 0, values.shape[1] - 1)
            if ends.shape[0] != values.shape[0]:
                raise PlotError(f"rollouts of instance {index}: {values.shape[0]} rollouts but "
                                f"{ends.shape[0]} end indices")
        return cls(values, success, out.quantity, ends)

    def paths(self):
        """``(states to draw, success)`` per rollout, each cut at its end index."""
        for k, (row, ok) in enumerate(zip(self.values, self.success)):
            end = len(row) - 1 if self.ends is None else int(self.ends[k])
            yield row[:end + 1], bool(ok)


@dataclass(frozen=True)
class CurvePoint:
    """One ARS iteration of one edge: ``reward`` of the current parameters and,
    when measured, the ``success`` probability; ``phase``: what was learned
    (:data:`PHASE_TITLES`: ``base``, ``kappa``, ``refine``, ``all`` or a baseline's
    name; another name is drawn under its own name)."""

    iteration: int
    reward: float | None
    success: float | None = None
    phase: str = "base"


# --------------------------------------------------------------------------- helpers


def _mpl():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        raise PlotError("plotting needs matplotlib: pip install matplotlib") from None
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib import patches
    from matplotlib.lines import Line2D
    return Figure, patches, Line2D


def _save(fig, out_path) -> None:
    if out_path is None:
        return
    path = Path(out_path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=_DPI, bbox_inches="tight")
    except (OSError, ValueError) as exc:
        raise PlotError(f"cannot write {path}: {exc}") from None


def _color(index: int, train) -> str:
    return TRAIN_COLOR if index in train else UNSEEN_COLOR


def _atoms(pred, out: list[Atom]) -> None:
    stack = [pred]
    while stack:  # iterative: predicates from deep specs never overflow the stack
        p = stack.pop()
        if isinstance(p, Atom):
            out.append(p)
        elif isinstance(p, (AndP, OrP)):
            stack.extend((p.right, p.left))
        elif isinstance(p, (tuple, list)):  # a constraint list of a ';' edge
            stack.extend(reversed(p))
        elif p is None or isinstance(p, TrueP):
            continue
        else:
            raise PlotError(f"cannot draw the predicate {p!r}")


def scene_atoms(instance) -> list[tuple[str, Atom]]:
    """``(role, atom)`` of every atomic predicate of an instance, in a stable order,
    without repeats; role ``target`` (an edge target or vertex region) or
    ``safety`` (an edge's or final vertex's safety constraint)."""
    seen: set[tuple[str, Atom]] = set()
    out: list[tuple[str, Atom]] = []

    def add(role: str, pred) -> None:
        found: list[Atom] = []
        _atoms(pred, found)
        for atom in found:
            if (role, atom) not in seen:
                seen.add((role, atom))
                out.append((role, atom))

    for edge in instance.edges:
        add("target", edge.target)
        add("safety", edge.safety)
    for vertex in instance.vertices:
        add("target", vertex.region)
        if vertex.final_safety is not None:
            add("safety", vertex.final_safety)
    return out


def _needs(atom: Atom) -> str | None:
    sig = catalog.PREDICATES.get(atom.kind)
    return sig.needs if sig is not None else None


def _is_spatial(instances) -> bool:
    """Drawn in the plane: every predicate reads the position (or there are none
    and the environment is a planar one)."""
    kinds = [_needs(a) for inst in instances for _, a in scene_atoms(inst)]
    if kinds:
        return all(k == "position" for k in kinds)
    return instances[0].env_name in ("car2d", "arm2link")


# --------------------------------------------------------------------------- trajectories


def plot_trajectories(instances: Sequence, rollouts: Mapping[int, Any], train,
                      out_path=None, title: str | None = None):
    """Geometry and sampled rollouts of ``instances`` (``ir.instantiate.Instance``);
    ``train``: the training indices (any container). See the module docstring."""
    instances = list(instances)
    if not instances:
        raise PlotError("no instances to draw")
    train = set(train)
    trajs = {int(i): Trajectories.coerce(int(i), data) for i, data in rollouts.items()}
    shown = {inst.index for inst in instances}
    extra = sorted(set(trajs) - shown)
    if extra:
        raise PlotError(f"rollouts given for instances {extra} that are not drawn")
    if _is_spatial(instances):
        fig = _plot_plane(instances, trajs, train, title)
    else:
        fig = _plot_series(instances, trajs, train, title)
    _save(fig, out_path)
    return fig


def _region_of(atom: Atom):
    if atom.kind == "reach":
        target = atom.arg("target")
        if isinstance(target, Ball):
            return target
        eps = atom.arg("eps")
        return Ball(tuple(target), float(eps if eps is not None else 0.0))
    return atom.arg("region")


def _plot_plane(instances, trajs, train, title):
    Figure, patches, Line2D = _mpl()
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_aspect("equal", adjustable="box")
    points: list[np.ndarray] = []
    n_inst = len(instances)

    # Which instances use each region: shared regions are grey, moving ones coloured.
    users: dict[tuple[str, object], list[int]] = {}
    for inst in instances:
        for role, atom in scene_atoms(inst):
            kind = "obstacle" if atom.kind == "avoid" else ("goal" if role == "target" else "safe")
            users.setdefault((kind, _region_of(atom)), []).append(inst.index)

    env0 = instances[0]
    if env0.env_name == "arm2link":
        _draw_arm(ax, patches, env0, points)

    failed_points: list[np.ndarray] = []
    drawn_kinds = set()
    shared_goal = moving_goal = False
    # obstacles first (under everything), then safe sets, then goals
    for layer in ("obstacle", "safe", "goal"):
        for (kind, region), idx in users.items():
            if kind != layer:
                continue
            ids = sorted(set(idx))
            shared = len(ids) == n_inst and n_inst > 1 or (n_inst == 1)
            if kind == "obstacle":
                face, edge, alpha, hatch = _OBSTACLE_FILL, _OBSTACLE_EDGE, 0.8, None
            elif shared:
                face, edge, alpha, hatch = _SHARED_FILL, _SHARED_EDGE, 0.45, None
                shared_goal = shared_goal or kind == "goal"
            else:
                moving_goal = moving_goal or kind == "goal"
                c = TRAIN_COLOR if any(i in train for i in ids) else UNSEEN_COLOR
                face, edge, alpha, hatch = c, c, 0.12, None
            style = "--" if kind == "safe" else "-"
            patch = _region_patch(patches, region, face, edge, alpha, style, hatch,
                                  fill=kind != "safe", z=1 if kind == "obstacle" else 2)
            ax.add_patch(patch)
            points.append(_region_corners(region))
            drawn_kinds.add(kind)

    # initial distributions, one per instance in its colour
    for inst in instances:
        c = _color(inst.index, train)
        init = inst.init
        if isinstance(init, Normal) and len(init.mean) == 2:
            r = float(init.std) * float(init.trunc)
            ax.add_patch(patches.Circle(init.mean, max(r, 1e-3), facecolor=c, edgecolor=c,
                                        alpha=0.25, lw=0.8, zorder=3))
            points.append(np.array([init.mean]) + [[-r, -r], [r, r]])
        elif isinstance(init, Uniform) and len(init.box.lo) == 2:
            ax.add_patch(_region_patch(patches, init.box, c, c, 0.25, "-", None, True, 3))
            points.append(_region_corners(init.box))

    # rollouts
    for inst in instances:
        t = trajs.get(inst.index)
        if t is None:
            continue
        if t.values.ndim != 3:
            raise PlotError(f"rollouts of instance {inst.index} are scalar, but this "
                            f"environment is drawn in the plane (expected positions)")
        c = _color(inst.index, train)
        for path, ok in t.paths():
            _draw_path(ax, path, c, ok)
            (points if ok else failed_points).append(path)
        points.append(t.values[:, 0])  # the starts

    _set_limits(ax, points, failed_points)

    handles = []
    if any(i in train for i in (inst.index for inst in instances)):
        handles.append(Line2D([], [], color=TRAIN_COLOR, lw=2, label="train"))
    if any(i not in train for i in (inst.index for inst in instances)):
        handles.append(Line2D([], [], color=UNSEEN_COLOR, lw=2, label="unseen"))
    handles.append(Line2D([], [], color="black", lw=1.2, ls="-", marker="o", ms=3.5,
                          label="successful rollout"))
    handles.append(Line2D([], [], color="black", lw=1.2, ls=":", marker="x", ms=4,
                          label="failed rollout"))
    if "goal" in drawn_kinds and shared_goal:
        handles.append(patches.Patch(facecolor=_SHARED_FILL, edgecolor=_SHARED_EDGE, alpha=0.6,
                                     label="region (all instances)"))
    if "goal" in drawn_kinds and moving_goal:
        handles.append(patches.Patch(facecolor="none", edgecolor="black",
                                     label="region of an instance (its colour)"))
    if "obstacle" in drawn_kinds:
        handles.append(patches.Patch(facecolor=_OBSTACLE_FILL, edgecolor=_OBSTACLE_EDGE,
                                     label="obstacle (avoid)"))
    if "safe" in drawn_kinds:
        handles.append(patches.Patch(facecolor="none", edgecolor=_SHARED_EDGE, ls="--",
                                     label="stay inside"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3,
              fontsize=7, frameon=False)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(title or _default_title(instances, train), fontsize=10)
    return fig


def _bbox(points) -> tuple[np.ndarray, np.ndarray] | None:
    if not points:
        return None
    allp = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in points])
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    if not len(allp):
        return None
    return allp.min(axis=0), allp.max(axis=0)


def _set_limits(ax, points, failed_points) -> None:
    """The view: the geometry, the starts and the successful rollouts; failed rollouts
    widen it by at most half its size (one that runs away is cut at the border)."""
    box = _bbox(points)
    failed = _bbox(failed_points)
    if box is None:
        box = failed
    if box is None:
        return
    lo, hi = box
    if failed is not None:
        span = np.maximum(hi - lo, 1.0)
        lo = np.maximum(np.minimum(lo, failed[0]), lo - 0.5 * span)
        hi = np.minimum(np.maximum(hi, failed[1]), hi + 0.5 * span)
    pad = 0.05 * float(max(hi - lo)) + 0.3
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)


def _default_title(instances, train) -> str:
    idx = [inst.index for inst in instances]
    n_train = sum(1 for i in idx if i in train)
    return (f"{instances[0].env_name}: instances {_ranges(idx)} "
            f"({n_train} train, {len(idx) - n_train} unseen)")


def _ranges(idx: Iterable[int]) -> str:
    idx = sorted(set(idx))
    parts, start, prev = [], None, None
    for i in idx:
        if start is None:
            start = prev = i
        elif i == prev + 1:
            prev = i
        else:
            parts.append(f"{start}..{prev}" if prev != start else str(start))
            start = prev = i
    if start is not None:
        parts.append(f"{start}..{prev}" if prev != start else str(start))
    return ", ".join(parts)


def _region_patch(patches, region, face, edge, alpha, style, hatch, fill, z):
    if isinstance(region, Box):
        (x0, y0), (x1, y1) = region.lo[:2], region.hi[:2]
        patch = patches.Rectangle((x0, y0), x1 - x0, y1 - y0)
    elif isinstance(region, Ball):
        patch = patches.Circle(tuple(region.center[:2]), float(region.radius))
    else:
        raise PlotError(f"cannot draw the region {region!r}")
    patch.set_facecolor(face if fill else "none")
    patch.set_edgecolor(edge)
    patch.set_linestyle(style)
    patch.set_linewidth(1.0)
    patch.set_zorder(z)
    if hatch:
        patch.set_hatch(hatch)
    if fill:
        # transparent fill, opaque outline
        from matplotlib.colors import to_rgba
        patch.set_facecolor(to_rgba(face, alpha))
    return patch


def _region_corners(region) -> np.ndarray:
    if isinstance(region, Box):
        return np.array([region.lo[:2], region.hi[:2]], dtype=float)
    c, r = np.asarray(region.center[:2], dtype=float), float(region.radius)
    return np.array([c - r, c + r])


def _draw_path(ax, path: np.ndarray, color: str, ok: bool) -> None:
    n = len(path)
    every = max(1, n // 15)
    if ok:
        ax.plot(path[:, 0], path[:, 1], color=color, lw=1.0, ls="-", marker="o", ms=2.2,
                markevery=every, alpha=0.75, zorder=4)
    else:
        ax.plot(path[:, 0], path[:, 1], color=color, lw=1.0, ls=":", marker="x", ms=3.2,
                markevery=every, alpha=0.75, zorder=4)
    ax.plot(path[:1, 0], path[:1, 1], "o", color=color, ms=3, zorder=5)


def _draw_arm(ax, patches, inst, points) -> None:
    """The arm's base, its reachable annulus and its pose at the first instance's start."""
    from spectrl_dsl.envs.arm2link import forward_kinematics, inverse_kinematics

    params = inst.params
    l1, l2 = float(params.get("l1", 1.0)), float(params.get("l2", 1.0))
    r_in, r_out = abs(l1 - l2), l1 + l2
    ax.add_patch(patches.Wedge((0.0, 0.0), r_out, 0, 360, width=r_out - r_in,
                               facecolor="#f0f0f0", edgecolor="#9a9a9a", lw=0.8, zorder=0))
    if isinstance(inst.init, Normal):
        start = inst.init.mean
    elif isinstance(inst.init, Uniform):
        start = inst.init.box.center
    else:
        start = forward_kinematics(0.0, math.pi / 2, l1, l2)
    t1, t2 = inverse_kinematics(start[0], start[1], l1, l2)
    elbow = (l1 * math.cos(float(t1)), l1 * math.sin(float(t1)))
    tip = forward_kinematics(float(t1), float(t2), l1, l2)
    ax.plot([0.0, elbow[0], float(tip[0])], [0.0, elbow[1], float(tip[1])], color="#6b6b6b",
            lw=3.0, solid_capstyle="round", alpha=0.55, zorder=3)
    ax.plot([elbow[0]], [elbow[1]], "o", color="#6b6b6b", ms=4, alpha=0.7, zorder=3)
    ax.plot([0.0], [0.0], "s", color="black", ms=7, zorder=5)
    ax.annotate("base", (0.0, 0.0), textcoords="offset points", xytext=(6, -10), fontsize=7)
    points.append(np.array([[0.0, 0.0], elbow]))


# ---- classic control: a quantity over time


def _series_spec(instances) -> tuple[str, str]:
    """(quantity, axis label): the quantity the predicates read."""
    quantity, label = None, None
    for inst in instances:
        for _, atom in scene_atoms(inst):
            need = _needs(atom)
            if need and need != "position":
                quantity = need
                break
        if quantity:
            break
    if quantity is None:
        raise PlotError(f"no predicate of {instances[0].env_name} names a quantity to draw")
    label = {"pole_angle": "pole angle (rad)", "angle": "pendulum angle (rad)",
             "tip_height": "tip height", "obs": "observation"}.get(quantity, quantity)
    return quantity, label


def _bands(inst) -> list[tuple[str, float, float]]:
    """(kind, lo, hi) bands where the instance's target predicates hold."""
    out = []
    for role, atom in scene_atoms(inst):
        if role != "target":
            continue
        if atom.kind in ("hold_angle", "reach_angle"):
            t, e = float(atom.arg("target")), float(atom.arg("eps"))
            out.append((atom.kind, t - e, t + e))
        elif atom.kind == "tip_above":
            out.append((atom.kind, float(atom.arg("height")), math.inf))
        elif atom.kind == "above":
            out.append((atom.kind, float(atom.arg("value")), math.inf))
        elif atom.kind == "below":
            out.append((atom.kind, -math.inf, float(atom.arg("value"))))
    return out


def _plot_series(instances, trajs, train, title):
    Figure, patches, Line2D = _mpl()
    quantity, label = _series_spec(instances)
    n = len(instances)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(3.0 * cols + 0.4, 2.3 * rows + 0.6))
    axes = [fig.add_subplot(rows, cols, k + 1) for k in range(n)]
    for k, (ax, inst) in enumerate(zip(axes, instances)):
        c = _color(inst.index, train)
        t = trajs.get(inst.index)
        horizon = 1
        if t is not None:
            values = t.values
            if values.ndim != 2:
                raise PlotError(f"rollouts of instance {inst.index} are positions, but "
                                f"{inst.env_name} is drawn as {quantity} over time")
            if quantity == "angle":  # wrapped as the predicate reads it
                values = (values + math.pi) % (2 * math.pi) - math.pi
            horizon = values.shape[1] - 1
            steps = np.arange(values.shape[1])
            every = max(1, values.shape[1] // 12)
            for row, ok in zip(values, t.success):  # over time: drawn whole
                ax.plot(steps, row, color=c, lw=0.9, ls="-" if ok else ":",
                        marker="o" if ok else "x", ms=2 if ok else 3, markevery=every, alpha=0.7)
            sub = f"  {int(np.sum(t.success))}/{len(t.success)} ok"
        else:
            sub = ""
        ylim = ax.get_ylim() if t is not None else None
        for kind, lo, hi in _bands(inst):
            lo_d = lo if math.isfinite(lo) else min(ax.get_ylim()[0], hi - 1.0)
            hi_d = hi if math.isfinite(hi) else max(ax.get_ylim()[1], lo + 1.0)
            ax.axhspan(lo_d, hi_d, color="#2ca02c", alpha=0.15, lw=0)
            for edge in (lo, hi):
                if math.isfinite(edge):
                    ax.axhline(edge, color="#2ca02c", lw=0.7, ls="--")
        if ylim is not None:  # the band never hides the data's range, nor stretches it
            edges = [e for b in _bands(inst) for e in b[1:] if math.isfinite(e)]
            lo_all, hi_all = min([ylim[0]] + edges), max([ylim[1]] + edges)
            margin = 0.08 * (hi_all - lo_all or 1.0)
            open_above = any(not math.isfinite(b[2]) for b in _bands(inst))
            open_below = any(not math.isfinite(b[1]) for b in _bands(inst))
            ax.set_ylim(lo_all - (margin if open_below else 0.0),
                        hi_all + (margin if open_above else 0.0))
        kind = "train" if inst.index in train else "unseen"
        params = ", ".join(f"{k}={v:g}" for k, v in inst.env_params if _varies(instances, k))
        ax.set_title(f"i = {inst.index} ({kind}){sub}" + (f"\n{params}" if params else ""),
                     fontsize=8, color=c)
        ax.tick_params(labelsize=7)
        ax.set_xlim(0, horizon)
        ax.grid(True, lw=0.3, alpha=0.5)
        if k % cols == 0:
            ax.set_ylabel(label, fontsize=8)
        if k >= n - cols:
            ax.set_xlabel("step", fontsize=8)
    handles = [Line2D([], [], color=TRAIN_COLOR, lw=2, label="train"),
               Line2D([], [], color=UNSEEN_COLOR, lw=2, label="unseen"),
               Line2D([], [], color="black", lw=1, ls="-", marker="o", ms=3, label="successful"),
               Line2D([], [], color="black", lw=1, ls=":", marker="x", ms=3, label="failed"),
               patches.Patch(facecolor="#2ca02c", alpha=0.3, label="predicate holds")]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(title or _default_title(instances, train), fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    return fig


def _varies(instances, name: str) -> bool:
    values = {dict(inst.env_params).get(name) for inst in instances}
    return len(values) > 1


# --------------------------------------------------------------------------- success bars


def _result_fields(r) -> tuple[int, float, bool]:
    if isinstance(r, Mapping):
        index = r.get("instance", r.get("index"))
        prob = r.get("success", r.get("probability"))
        if "train" in r:
            train = bool(r["train"])
        else:
            train = r.get("kind") == "train"
    else:
        index, prob = getattr(r, "index", None), getattr(r, "success", None)
        train = bool(getattr(r, "train", False))
    if index is None or prob is None:
        raise PlotError(f"a result needs an instance and a success probability, got {r!r}")
    return int(index), float(prob), train


def plot_success(results: Iterable, threshold: float = 0.9, out_path=None,
                 title: str | None = None):
    """A bar per instance: its success probability, blue (train) or red (unseen),
    hatched when it fails (probability <= ``threshold``), and the threshold line.

    ``results``: ``generator.Evaluation`` objects or dicts with ``instance``,
    ``success`` and ``kind`` (``train``/``unseen``) or ``train`` (bool).
    """
    Figure, patches, Line2D = _mpl()
    rows = sorted((_result_fields(r) for r in results), key=lambda x: x[0])
    if not rows:
        raise PlotError("no results to draw")
    n = len(rows)
    fig = Figure(figsize=(max(4.0, 0.38 * n + 1.6), 3.4))
    ax = fig.add_subplot(1, 1, 1)
    xs = np.arange(n)
    for x, (index, prob, train) in zip(xs, rows):
        c = TRAIN_COLOR if train else UNSEEN_COLOR
        passed = prob > threshold
        ax.bar(x, prob, width=0.75, color=c if passed else "white", edgecolor=c,
               hatch=None if passed else "////", lw=1.0)
    ax.axhline(threshold, color="black", ls="--", lw=1.0)
    ax.text(n - 0.5, threshold + 0.015, f"threshold {threshold:g}", ha="right", va="bottom",
            fontsize=7)
    ax.set_xticks(xs)
    ax.set_xticklabels([str(r[0]) for r in rows], fontsize=7)
    ax.set_xlim(-0.6, n - 0.4)
    ax.set_ylim(0, 1.08)
    ax.set_xlabel("instance i")
    ax.set_ylabel("success probability")
    ax.grid(True, axis="y", lw=0.3, alpha=0.5)
    n_train_ok = sum(1 for _, p, t in rows if t and p > threshold)
    n_train = sum(1 for _, _, t in rows if t)
    n_unseen_ok = sum(1 for _, p, t in rows if not t and p > threshold)
    ax.set_title(title or f"successful: {n_train_ok}/{n_train} train, {n_unseen_ok} unseen",
                 fontsize=10)
    handles = [patches.Patch(facecolor=TRAIN_COLOR, label="train"),
               patches.Patch(facecolor=UNSEEN_COLOR, label="unseen"),
               patches.Patch(facecolor="white", edgecolor="black", hatch="////",
                             label=f"failed (<= {threshold:g})")]
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16),
              ncol=3, frameon=False)
    _save(fig, out_path)
    return fig


# --------------------------------------------------------------------------- training curves


def _coerce_points(edge: str, records) -> list[CurvePoint]:
    out = []
    for r in records:
        if isinstance(r, CurvePoint):
            out.append(r)
        elif isinstance(r, Mapping):
            if "iteration" not in r or "reward" not in r:
                raise PlotError(f"edge {edge}: a curve record needs 'iteration' and 'reward', got {r!r}")
            out.append(CurvePoint(int(r["iteration"]), _num(r["reward"]), _num(r.get("success")),
                                  str(r.get("phase", "base"))))
        else:
            raise PlotError(f"edge {edge}: a curve record must be a CurvePoint or a dict, got {r!r}")
    return out


def _num(x) -> float | None:
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


#: The column title of each training phase (:attr:`CurvePoint.phase`), named as ``spectrl
#: run`` names what the method learned: ``base`` and ``kappa`` (GenRL's base policy and
#: kappa coefficients), ``refine`` (``genrl-ir``'s refinement of the edge policy on every
#: training instance: its kappa template is off, the run says ``kappa template off``),
#: ``all`` (``genrl-ir`` with ``ir_fit = all``: one policy fitted on every training
#: instance from the start) and the baselines' one policy per edge.
PHASE_TITLES = {"base": "base policy (ARS on instance 0)",
                "kappa": "kappa coefficients (softmin over instances)",
                "refine": "refinement on every training instance (softmin; kappa template off)",
                "all": "one policy on every training instance (softmin; kappa template off)",
                "base1": "base1: one policy per edge, updated per instance in turn",
                "base2": "base2: one policy per edge, on the softmin over instances",
                "base3": "base3: base2 with the instance index as an input"}
_PHASE_ORDER = ("base", "all", "kappa", "refine")


def plot_training_curves(metrics: Mapping[str, Sequence], out_path=None, title: str | None = None):
    """Reward (and success, where recorded) per ARS iteration, one line per edge.

    ``metrics``: edge id (e.g. ``"v0->v1"``) -> :class:`CurvePoint` records or
    dicts ``{"iteration", "reward", "success"?, "phase"?}``. One column per
    phase present (``base``, ``all``, ``kappa``, ``refine``, then any other, each titled
    as :data:`PHASE_TITLES` says), a reward row and, when any record has a success
    value, a success row.
    """
    Figure, patches, Line2D = _mpl()
    curves = {edge: _coerce_points(edge, recs) for edge, recs in metrics.items()}
    curves = {e: pts for e, pts in curves.items() if pts}
    if not curves:
        raise PlotError("no training curves to draw")
    phases = [p for p in _PHASE_ORDER if any(pt.phase == p for pts in curves.values() for pt in pts)]
    phases += sorted({pt.phase for pts in curves.values() for pt in pts} - set(phases))
    has_success = any(pt.success is not None for pts in curves.values() for pt in pts)
    rows = 2 if has_success else 1
    fig = Figure(figsize=(4.6 * len(phases) + 0.6, 2.9 * rows + 0.5))
    colors = [f"C{k % 10}" for k in range(len(curves))]
    axes = {}
    for r in range(rows):
        for c, phase in enumerate(phases):
            share = axes.get((0, phase))
            axes[(r, phase)] = fig.add_subplot(rows, len(phases), r * len(phases) + c + 1,
                                               sharex=share)
    for color, (edge, pts) in zip(colors, curves.items()):
        for phase in phases:
            sel = [p for p in pts if p.phase == phase]
            if not sel:
                continue
            it = [p.iteration for p in sel]
            rew = [np.nan if p.reward is None else p.reward for p in sel]
            axes[(0, phase)].plot(it, rew, color=color, lw=1.1, label=edge)
            if has_success:
                suc = [np.nan if p.success is None else p.success for p in sel]
                axes[(1, phase)].plot(it, suc, color=color, lw=1.1, label=edge)
    for (r, phase), ax in axes.items():
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.tick_params(labelsize=7)
        if r == 0:
            ax.set_title(PHASE_TITLES.get(phase, phase), fontsize=9)
            ax.set_ylabel("reward", fontsize=8)
        else:
            ax.set_ylabel("success probability", fontsize=8)
            ax.set_ylim(-0.02, 1.02)
            if not any(p.success is not None for pts in curves.values() for p in pts
                       if p.phase == phase):
                ax.text(0.5, 0.5, "success not recorded in this phase", ha="center",
                        va="center", fontsize=8, color="#777777", transform=ax.transAxes)
        if r == rows - 1:
            ax.set_xlabel("ARS iteration", fontsize=8)
    first = axes[(0, phases[0])]
    first.legend(fontsize=7, loc="lower right", title="edge", title_fontsize=7, framealpha=0.85)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(fig, out_path)
    return fig


def _phase_names(method, training: Mapping) -> dict[str, str]:
    """The phases of an edge's ``base_curve`` and ``kappa_curve``, named after what its
    method learned (:data:`PHASE_TITLES`): a baseline's one policy under its name;
    ``ir_fit = all``'s one policy as ``all``; a second curve with the kappa template off
    (``genrl-ir``'s refinement on every training instance) as ``refine``."""
    entry = REGISTRY.get(method) if isinstance(method, str) else None
    if entry is not None and entry.family == "baseline":
        return {"base": entry.name, "kappa": "kappa"}
    off = training.get("template") == "off"
    return {"base": "all" if off and training.get("fit") == "all" else "base",
            "kappa": "refine" if off else "kappa"}


def curves_from_manifest(manifest: Mapping) -> dict[str, list[CurvePoint]]:
    """The training curves recorded in an artifact's manifest (``edges[*].training``:
    ``base_curve`` and ``kappa_curve``, the reward of theta per ARS iteration, and
    ``base_success``/``kappa_success`` when recorded), each point's phase named after
    what the artifact's ``method`` learned (:func:`_phase_names`, :data:`PHASE_TITLES`)."""
    out: dict[str, list[CurvePoint]] = {}
    method = manifest.get("method", "genrl")
    for entry in manifest.get("edges", []):
        edge = entry.get("id") or f"{entry.get('source')}->{entry.get('dest')}"
        training = entry.get("training") or {}
        names = _phase_names(method, training)
        points = []
        for phase in ("base", "kappa"):
            rewards = training.get(f"{phase}_curve") or []
            success = training.get(f"{phase}_success") or [None] * len(rewards)
            for k, (rew, suc) in enumerate(zip(rewards, success)):
                points.append(CurvePoint(k, _num(rew), _num(suc), names[phase]))
        out[edge] = points
    return out


# --------------------------------------------------------------------------- sampling


def sample_trajectories(generator, indices: Iterable[int], rollouts: int = 20,
                        seed: int = 0, horizon: int | None = None) -> dict[int, Trajectories]:
    """``rollouts`` rollouts of each instance's own path policy from a policy
    generator (``spectrl_dsl.generator.load_generator``), with the path monitor's
    verdict per rollout, in the quantity :func:`plot_trajectories` draws."""
    out: dict[int, Trajectories] = {}
    for i in indices:
        policy = generator.policy(int(i))
        states = policy.rollout(int(rollouts), seed=seed, horizon=horizon)
        inst = policy.instance
        q = generator.env.quantities(states, inst.params)
        verdict = _monitor(policy, q)
        success = np.asarray(verdict.success, dtype=bool)
        ends = None
        if _is_spatial([inst]):
            values, quantity = q["position"], "position"
            # a successful rollout is drawn until it completes its path, as in the paper
            done = verdict.switch_times[:, -1]
            ends = np.where(success & (done >= 0), done, values.shape[1] - 1)
        else:
            quantity, _ = _series_spec([inst])
            values = q[quantity]
            if values.ndim == 3:  # obs: the component the predicate reads
                dims = [int(a.arg("dim")) for _, a in scene_atoms(inst) if a.kind in ("above", "below")]
                values = values[..., dims[0] if dims else 0]
        out[int(i)] = Trajectories(np.asarray(values, dtype=float), success, quantity, ends)
    return out


def _monitor(policy, q):
    """The path monitor's verdict on a policy's rollouts (success and switch times)."""
    from spectrl_dsl.envs.monitor import PathEdge, monitor_path

    inst = policy.instance
    path = [PathEdge(inst.edge(*k).target, inst.edge(*k).safety) for k in policy.edges]
    final = inst.vertex(policy.path[-1]).final_safety
    return monitor_path(q, path, final_safety=final)
