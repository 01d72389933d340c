"""Edge observations built from the instance's own predicates (the ``genrl-ir`` method).

The compiler knows, for every instance ``i``, the exact predicates of every
edge (``ir.instantiate``): where the edge's target region is and which regions
its safety constraint avoids. The paper's kappa has to discover from rewards
how instance ``i``'s policy differs from instance 0's; an edge policy that
*observes* the instance's geometry needs no such discovery: the same policy
reads a different observation in every instance.

An :class:`ObservationLayout` (one per trained generator: every edge policy
has the same input width) is either

* ``relative``, for environments whose predicates read a ``position``
  (``car2d``, ``arm2link``): the vector ``g_i - p`` from the position to the
  centre of the edge's target region in instance ``i``, clipped to length
  ``clip`` (an edge constant: a far goal reads like a goal at distance
  ``clip`` in the same direction, so distances beyond the training ones
  stay in the input range the policy was trained on), followed, for each of
  ``obstacles`` slots, by the corners ``lo - p`` and ``hi - p`` of a box the
  edge's safety constraint avoids (``avoid(ball)`` as its bounding box; empty
  slots read 0);
* ``env``, for every other environment (classic control): the environment's
  own observation followed by the environment parameters that vary across
  instances (a pole length, a mass), as the IR gives them.

Two options of a ``relative`` layout, both built from the same predicates:

* ``detour > 0`` (a margin): the vector the policy reads is not ``g_i - p``
  but the vector to the next *waypoint* of the shortest path from ``p`` to
  ``g_i`` around the edge's avoided boxes, each grown by ``detour``
  (:func:`waypoints`: a visibility graph over the grown boxes' corners, solved
  per row); the boxes are then not observed themselves. A learned reach then
  goes around whatever the instance's safety constraint avoids;
* ``frame = "goal"``: the observation is written in the frame whose first axis
  points along that vector (so it reads ``(|w|, 0)``, and a box its nearest
  point and its centre, which turn with the scene), and the policy's action is
  a displacement in that frame, rotated back and turned into the environment's
  own action by its ``position_action`` (car2d: speed and heading). A policy
  learned for one direction is then the same policy for every direction. Only
  for environments with ``position_action``.

The numbers of instance ``i`` travel with its rows as extra per-row
parameters (:func:`edge_features`, names starting with ``__``), the same way
instance parameters do; :class:`ObservedEnv` wraps the environment, strips
them before the dynamics, and computes the observation from them.

The baseline ``base3`` reads one input more, the normalised instance index, the same
way (:class:`IndexedEnv`, the parameter :data:`INDEX_PARAM`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from spectrl_dsl.envs.base import InputEnv, frame_displacement
from spectrl_dsl.learn.settings import SettingError
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, Pred

__all__ = ["ObservationLayout", "ObservedEnv", "target_point", "avoided_boxes", "plan_layout",
           "narrowings",
           "edge_features", "goal_clip", "waypoints", "detour_graph", "IndexedEnv",
           "INDEX_PARAM"]

GOAL = ("__goal_x", "__goal_y")
CLIP = "__goal_clip"


def _box_names(k: int) -> tuple[str, str, str, str]:
    return tuple(f"__obstacle{k}_{n}" for n in ("lo_x", "lo_y", "hi_x", "hi_y"))  # type: ignore[return-value]


@dataclass(frozen=True)
class ObservationLayout:
    """What an edge policy of the ``genrl-ir`` method observes (see the module docstring)."""

    kind: str                       # "relative" or "env"
    obstacles: int = 0              # box slots (relative only)
    env_params: tuple[str, ...] = ()
    frame: str = "world"            # "world" or "goal" (relative only)
    detour: float = 0.0             # waypoint margin around avoided boxes; 0: off
    state: tuple[int, ...] = ()     # the environment's observation components also read
                                    # (relative only: a velocity, which a position lacks)
    #: what of the spec this layout does not observe as written, and what it does instead
    #: (:func:`narrowings`): said before training, recorded in the artifact
    narrowed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("relative", "env"):
            raise ValueError(f"observation layout kind must be 'relative' or 'env', got {self.kind!r}")
        if int(self.obstacles) != self.obstacles or self.obstacles < 0:
            raise ValueError(f"obstacle slots must be an integer >= 0, got {self.obstacles!r}")
        if self.kind == "env" and self.obstacles:
            raise ValueError("an 'env' layout has no obstacle slots")
        if self.frame not in ("world", "goal"):
            raise ValueError(f"observation frame must be 'world' or 'goal', got {self.frame!r}")
        detour = float(self.detour)
        if not (np.isfinite(detour) and detour >= 0):
            raise ValueError(f"the detour margin must be a finite number >= 0, got {self.detour!r}")
        if self.kind == "env" and (self.frame != "world" or detour):
            raise ValueError("an 'env' layout has neither a goal frame nor detours")
        object.__setattr__(self, "detour", detour)
        object.__setattr__(self, "env_params", tuple(str(n) for n in self.env_params))
        state = tuple(self.state)
        if any(int(k) != k or k < 0 for k in state) or len(set(state)) != len(state):
            raise ValueError(f"observed state components must be distinct indices >= 0, "
                             f"got {self.state!r}")
        if state and (self.kind != "relative" or self.frame != "world"):
            raise ValueError("state components are read by a 'relative' layout in the world "
                             "frame only")
        object.__setattr__(self, "state", tuple(int(k) for k in state))
        object.__setattr__(self, "narrowed", tuple(str(n) for n in self.narrowed))

    def feature_names(self) -> tuple[str, ...]:
        """The per-row parameters :class:`ObservedEnv` reads (besides ``env_params``)."""
        if self.kind == "env":
            return ()
        names: list[str] = [*GOAL, CLIP]
        for k in range(self.obstacles):
            names.extend(_box_names(k))
        return tuple(names)

    @property
    def observed_obstacles(self) -> int:
        """Box slots the policy reads (none when it reads waypoints instead)."""
        return 0 if self.detour else self.obstacles

    def obs_dim(self, env_obs_dim: int) -> int:
        base = (2 + 4 * self.observed_obstacles + len(self.state) if self.kind == "relative"
                else env_obs_dim)
        return base + len(self.env_params)

    def describe(self) -> str:
        if self.kind == "env":
            extra = f" + {', '.join(self.env_params)}" if self.env_params else ""
            return f"env observation{extra}"
        parts = [f"waypoint vector (detours {self.detour:g} around {self.obstacles} "
                 f"box{'es' if self.obstacles != 1 else ''})" if self.detour else "goal vector"]
        if self.observed_obstacles:
            parts.append(f"{self.obstacles} obstacle box{'es' if self.obstacles > 1 else ''}")
        if self.state:
            parts.append(f"observation components {', '.join(map(str, self.state))}")
        parts.extend(self.env_params)
        text = " + ".join(parts)
        return text + (", in the goal frame" if self.frame == "goal" else "")

    def to_dict(self) -> dict:
        out = {"kind": self.kind, "obstacles": self.obstacles, "env_params": list(self.env_params),
               "frame": self.frame, "detour": self.detour}
        if self.state:   # (absent where empty: the layouts written before it stay the same)
            out["state"] = list(self.state)
        if self.narrowed:
            out["narrowed"] = list(self.narrowed)
        out["description"] = self.describe()
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> "ObservationLayout":
        return cls(str(data["kind"]), int(data.get("obstacles", 0)),
                   tuple(str(n) for n in data.get("env_params", ())),
                   str(data.get("frame", "world")), float(data.get("detour", 0.0)),
                   tuple(int(k) for k in data.get("state", ())),
                   tuple(str(n) for n in data.get("narrowed", ())))


# --------------------------------------------------------------------------- predicates


def _atoms(pred: Pred) -> Iterable[Atom]:
    stack = [pred]
    while stack:
        p = stack.pop()
        if isinstance(p, (AndP, OrP)):
            stack.extend((p.right, p.left))  # left first
        elif isinstance(p, Atom):
            yield p


def _centre(region) -> tuple[float, float] | None:
    if isinstance(region, Box):
        return tuple(float(x) for x in region.center)  # type: ignore[return-value]
    if isinstance(region, Ball):
        return tuple(float(x) for x in region.center)  # type: ignore[return-value]
    if isinstance(region, tuple) and len(region) == 2:
        return float(region[0]), float(region[1])
    return None


def target_point(pred: Pred) -> tuple[float, float] | None:
    """The centre of the first ``reach``/``inside`` atom of ``pred`` (left to right), or None."""
    for atom in _atoms(pred):
        if atom.kind == "reach":
            point = _centre(atom.arg("target"))
        elif atom.kind == "inside":
            point = _centre(atom.arg("region"))
        else:
            continue
        if point is not None and len(point) == 2:
            return point
    return None


def avoided_boxes(*preds: Pred) -> tuple[Box, ...]:
    """The regions ``avoid``-ed anywhere in ``preds`` as boxes (a ball as its bounding box),
    each once, in order of appearance."""
    seen: list[Box] = []
    for pred in preds:
        for atom in _atoms(pred):
            if atom.kind != "avoid":
                continue
            region = atom.arg("region")
            if isinstance(region, Ball):
                r = float(region.radius)
                region = Box(tuple(c - r for c in region.center), tuple(c + r for c in region.center))
            if isinstance(region, Box) and len(region.lo) == 2 and region not in seen:
                seen.append(region)
    return tuple(seen)


def plan_layout(env, instances: Sequence, keys: Sequence[tuple[str, str]],
                varying_params: Sequence[str], frame: str = "world",
                detour: float = 0.0) -> ObservationLayout:
    """The layout for ``env`` and the edges ``keys`` of the (training) ``instances``:
    ``relative`` when the environment has a position and every edge's target a centre in
    every instance, with as many obstacle slots as the most an edge avoids; else ``env``.
    ``frame``: ``world``, ``goal``, or ``auto`` (``goal`` where the environment has a
    ``position_action``); ``frame`` and ``detour`` apply to ``relative`` layouts only."""
    probe = env.quantities(np.zeros((1, env.state_dim)))
    spatial = "position" in probe and np.shape(probe["position"])[-1] == 2
    if spatial and keys:
        most = 0
        for inst in instances:
            for key in keys:
                edge = inst.edge(*key)
                if target_point(edge.target) is None:
                    spatial = False
                    break
                most = max(most, len(avoided_boxes(edge.safety, edge.target)))
            if not spatial:
                break
        if spatial:
            if frame == "auto":
                frame = "goal" if hasattr(env, "position_action") else "world"
            if frame == "goal" and not hasattr(env, "position_action"):
                raise SettingError(f"ir_frame = goal needs displacement actions, which "
                                   f"{getattr(env, 'name', 'this environment')} does not have "
                                   f"(use ir_frame = world or auto)")
            state = tuple(getattr(env, "observed_state", ())) if frame == "world" else ()
            return ObservationLayout("relative", most, tuple(varying_params), frame,
                                     detour if most else 0.0, state)
    return ObservationLayout("env", 0, tuple(varying_params))


def _walk(pred: Pred, under_or: bool = False):
    """Every atom of ``pred`` with whether an ``or`` is above it."""
    if isinstance(pred, OrP):
        yield from _walk(pred.left, True)
        yield from _walk(pred.right, True)
    elif isinstance(pred, AndP):
        yield from _walk(pred.left, under_or)
        yield from _walk(pred.right, under_or)
    elif isinstance(pred, Atom):
        yield pred, under_or


def narrowings(layout: ObservationLayout, env, instances: Sequence, keys) -> tuple[str, ...]:
    """What of the edges' predicates ``layout`` does not observe as written, each with what
    it observes instead (one line per construct and edge, in edge order); empty where it
    observes everything. A ``relative`` layout reads one target centre and ``avoid`` boxes;
    the rest of a predicate still shapes the reward, so the policy may learn it, but it is not
    in the observation."""
    out: list[str] = []

    def say(text: str) -> None:
        if text not in out:
            out.append(text)

    if layout.kind == "env":
        quantities = env.quantities(np.zeros((1, env.state_dim)))
        if "position" not in quantities:   # classic control: nothing to narrow
            return ()
        probe = instances[0] if instances else None
        for key in keys:
            if probe is not None and target_point(probe.edge(*key).target) is None:
                say(f"edge {key[0]}->{key[1]}: its target has no centre to observe (no reach "
                    f"or inside atom); every edge reads the environment's own observation "
                    f"instead of goal and obstacle vectors")
                break
        return tuple(out)
    for inst in instances[:1]:
        for key in keys:
            edge = inst.edge(*key)
            name = f"edge {key[0]}->{key[1]}"
            if isinstance(edge.target, OrP) or any(o for a, o in _walk(edge.target)
                                                   if a.kind in ("reach", "inside")):
                say(f"{name}: an `or` target is observed as the centre of its first reach or "
                    f"inside disjunct only")
            for atom, under_or in _walk(edge.safety):
                if atom.kind in ("inside", "above", "below", "hold_angle", "reach_angle",
                                 "tip_above", "reach"):
                    say(f"{name}: the safety constraint {atom.kind}(...) is not observed (only "
                        f"avoid boxes are); it acts through the reward only")
                elif atom.kind == "avoid":
                    if isinstance(atom.arg("region"), Ball):
                        say(f"{name}: avoid(ball) is observed as the ball's bounding box")
                    if under_or:
                        say(f"{name}: avoid(a) or avoid(b) is observed as avoiding both")
    if layout.detour:
        for inst in instances:
            for key in keys:
                edge = inst.edge(*key)
                boxes = avoided_boxes(edge.safety, edge.target)
                point = target_point(edge.target)
                if not boxes or point is None:
                    continue
                lo = np.array([b.lo for b in boxes], dtype=np.float64)
                hi = np.array([b.hi for b in boxes], dtype=np.float64)
                _, dist = detour_graph(np.asarray(point, dtype=np.float64), lo, hi,
                                       layout.detour)
                if not np.isfinite(dist).any():
                    say(f"edge {key[0]}->{key[1]} (instance {inst.index}): no path round its "
                        f"avoided boxes (grown by the detour margin {layout.detour:g}) reaches "
                        f"the target; where the straight line is blocked the waypoint is the "
                        f"target itself, through the boxes (lower ir_detour, or "
                        f"--set ir_detour=0 to observe the boxes instead)")
    return tuple(out)


def edge_features(layout: ObservationLayout, edge, clip: float) -> dict[str, float]:
    """Instance ``i``'s numbers for one edge (``edge``: its ``InstanceEdge``)."""
    if layout.kind == "env":
        return {}
    point = target_point(edge.target)
    if point is None:
        raise ValueError(f"edge {edge.key}: its target has no centre to observe")
    out = {GOAL[0]: point[0], GOAL[1]: point[1], CLIP: float(clip)}
    boxes = avoided_boxes(edge.safety, edge.target)
    if len(boxes) > layout.obstacles:
        raise ValueError(f"edge {edge.key} avoids {len(boxes)} regions; the layout has "
                         f"{layout.obstacles} slots")
    for k in range(layout.obstacles):
        names = _box_names(k)
        if k < len(boxes):
            values = (*boxes[k].lo, *boxes[k].hi)
        else:
            values = (np.nan,) * 4  # an empty slot (observed as 0)
        out.update({n: float(v) for n, v in zip(names, values)})
    return out


def goal_clip(layout: ObservationLayout, env, starts: np.ndarray, edge, factor: float) -> float:
    """The clip length of an edge: ``factor`` times the median distance from instance
    0's start states to its goal (0 or an ``env`` layout: no clipping, ``inf``)."""
    if layout.kind == "env" or not factor > 0:
        return float("inf")
    pos = np.asarray(env.quantities(np.asarray(starts, dtype=np.float64))["position"])
    point = np.asarray(target_point(edge.target), dtype=np.float64)
    distance = float(np.median(np.linalg.norm(pos - point, axis=-1)))
    return max(factor * distance, 1e-3)


# --------------------------------------------------------------------------- waypoints


def _hits(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether the segment ``a -> b`` passes through the open box ``(lo, hi)``
    (slab test, broadcast over leading axes; a NaN box is never hit):
    :func:`_segment_hits` of the components."""
    return _segment_hits(a[..., 0], a[..., 1], b[..., 0], b[..., 1],
                         lo[..., 0], lo[..., 1], hi[..., 0], hi[..., 1])


def _inside(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.all((p > lo) & (p < hi), axis=-1)


def _test_boxes(point, lo, hi, half_lo, half_hi):
    """Per box, the box a segment from or to ``point`` must keep out of: the one grown
    by half the margin, or the box itself where ``point`` lies inside the grown one."""
    inside = _inside(point[..., None, :], half_lo, half_hi)[..., None]
    return (np.where(inside, lo, half_lo)[..., None, :, :],
            np.where(inside, hi, half_hi)[..., None, :, :])


def _clear(a, b, box_lo, box_hi):
    """Segments ``a -> b`` ``(..., M, 2)`` that pass through none of the boxes -> ``(..., M)``."""
    return ~np.any(_hits(a[..., None, :], b[..., None, :], box_lo, box_hi), axis=-1)


def detour_graph(goal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of :func:`waypoints` that does not depend on the position: the grown
    boxes' corners ``(..., 4K, 2)`` and each corner's shortest distance to ``goal``
    ``(..., 4K)`` (``inf`` where none), by Bellman-Ford over the corners."""
    goal = np.asarray(goal, dtype=np.float64)
    k = lo.shape[-2]
    m = 4 * k
    half_lo, half_hi = lo - margin / 2, hi + margin / 2
    g_lo, g_hi = lo - margin, hi + margin
    corners = np.stack([g_lo, np.stack([g_hi[..., 0], g_lo[..., 1]], axis=-1), g_hi,
                        np.stack([g_lo[..., 0], g_hi[..., 1]], axis=-1)], axis=-2)
    corners = corners.reshape(corners.shape[:-3] + (m, 2))
    goal_m = np.broadcast_to(goal[..., None, :], corners.shape)
    dist = np.where(_clear(corners, goal_m, *_test_boxes(goal, lo, hi, half_lo, half_hi)),
                    np.linalg.norm(corners - goal_m, axis=-1), np.inf)
    dist = np.where(np.isnan(dist), np.inf, dist)
    a = np.broadcast_to(corners[..., :, None, :], corners.shape[:-2] + (m, m, 2))
    b = np.broadcast_to(corners[..., None, :, :], corners.shape[:-2] + (m, m, 2))
    flat = a.shape[:-3] + (m * m, 2)
    blo, bhi = half_lo[..., None, :, :], half_hi[..., None, :, :]
    pair_clear = _clear(a.reshape(flat), b.reshape(flat), blo, bhi).reshape(a.shape[:-1])
    pair = np.where(pair_clear, np.linalg.norm(a - b, axis=-1), np.inf)
    pair = np.where(np.isnan(pair), np.inf, pair)
    for _ in range(m):
        dist = np.minimum(dist, np.min(pair + dist[..., None, :], axis=-1))
    return corners, dist


def _distinct_detour_graph(goal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                           margin: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`detour_graph` of per-row ``goal (..., 2)``, ``lo``/``hi`` ``(..., K, 2)``,
    solved once per distinct row (a batch holds a few instances' numbers, each repeated
    over its rows and steps) and gathered back: each row's graph depends on its own
    numbers only, so the result is the same, bit for bit."""
    lead = goal.shape[:-1]
    k = lo.shape[-2]
    rows = int(np.prod(lead))
    if rows < 64:
        return detour_graph(goal, lo, hi, margin)
    flat = np.concatenate([goal.reshape(rows, 2), lo.reshape(rows, 2 * k),
                           hi.reshape(rows, 2 * k)], axis=1)
    # distinct by their bits (NaN, the empty slot, is then equal to itself)
    _, first, inverse = np.unique(np.ascontiguousarray(flat).view(np.int64), axis=0,
                                  return_index=True, return_inverse=True)
    corners, dist = detour_graph(flat[first, :2], flat[first, 2:2 + 2 * k].reshape(-1, k, 2),
                                 flat[first, 2 + 2 * k:].reshape(-1, k, 2), margin)
    inverse = inverse.reshape(-1)
    return (corners[inverse].reshape(lead + corners.shape[-2:]),
            dist[inverse].reshape(lead + dist.shape[-1:]))


def waypoints(pos: np.ndarray, goal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              margin: float, graph: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The next waypoint of the shortest path from ``pos`` to ``goal`` around boxes.

    ``pos``, ``goal``: ``(..., 2)``; ``lo``, ``hi``: ``(..., K, 2)`` (a NaN box is
    absent). The path may turn only at the corners of the boxes grown by
    ``margin``; it must keep out of the boxes grown by ``margin / 2`` (or, for a
    segment from ``pos`` or to ``goal`` lying inside one of those, out of the box
    itself). Returns ``goal`` where the straight segment is clear or no detour
    exists, else the first corner of the shortest detour. ``graph``:
    :func:`detour_graph` of the same goal and boxes, when the caller keeps it.
    The same as ``DetourPlan(pos.shape[:-1], goal, lo, hi, margin, graph).next(pos)``;
    a rollout, which asks at every step with the same goal and boxes, keeps the plan.
    """
    pos = np.asarray(pos, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if lo.shape[-2] == 0:
        return np.broadcast_to(goal, pos.shape)
    return DetourPlan(pos.shape[:-1], goal, lo, hi, margin, graph).next(pos)


class DetourPlan:
    """The part of :func:`waypoints` that does not depend on the position, laid out once
    for rows of shape ``lead``: the goal's and the boxes' components (the boxes also grown
    by ``margin / 2``) and the detour graph's corners and distances, each a contiguous
    array over the rows. :meth:`next` is then the per-step part, written on the two
    components a box at a time: the same operations on the same numbers as before the
    plan was kept, so the same bits."""

    __slots__ = ("lead", "goal", "gx", "gy", "boxes", "cx", "cy", "dist")

    def __init__(self, lead: tuple[int, ...], goal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 margin: float, graph: tuple[np.ndarray, np.ndarray] | None = None):
        goal = np.asarray(goal, dtype=np.float64)
        corners, dist = detour_graph(goal, lo, hi, margin) if graph is None else graph
        lead = np.broadcast_shapes(tuple(lead), goal.shape[:-1], lo.shape[:-2], hi.shape[:-2],
                                   corners.shape[:-2], dist.shape[:-1])

        def rows(a, tail=()):   # a contiguous copy (ascontiguousarray would make 0-d 1-d)
            return np.broadcast_to(a, lead + tail).copy()

        self.lead = lead
        self.goal = rows(goal, (2,))
        self.gx, self.gy = self.goal[..., 0].copy(), self.goal[..., 1].copy()
        boxes = []
        for j in range(lo.shape[-2]):
            lx, ly, hx, hy = (rows(a) for a in (lo[..., j, 0], lo[..., j, 1],
                                                hi[..., j, 0], hi[..., j, 1]))
            boxes.append((lx, ly, hx, hy,
                          lx - margin / 2, ly - margin / 2, hx + margin / 2, hy + margin / 2))
        self.boxes = tuple(boxes)
        m = corners.shape[-2]
        self.cx, self.cy = rows(corners[..., 0], (m,)), rows(corners[..., 1], (m,))
        self.dist = rows(dist, (m,))

    def next(self, pos: np.ndarray) -> np.ndarray:
        """The next waypoint ``(*lead, 2)`` from positions ``pos`` (broadcast to the rows)."""
        pos = np.broadcast_to(np.asarray(pos, dtype=np.float64), self.lead + (2,))
        px, py = pos[..., 0], pos[..., 1]
        # First the straight segment to the goal, then, only on the rows it does not clear,
        # the corners (each row's result depends on its own numbers only).
        direct = np.ones(self.lead, dtype=bool)
        kept = []
        for lx, ly, hx, hy, hlx, hly, hhx, hhy in self.boxes:
            inside = (px > hlx) & (px < hhx) & (py > hly) & (py < hhy)
            box = (np.where(inside, lx, hlx), np.where(inside, ly, hly),
                   np.where(inside, hx, hhx), np.where(inside, hy, hhy))
            direct &= ~_segment_hits(px, py, self.gx, self.gy, *box)
            kept.append(box)
        out = self.goal.copy()
        if direct.all():
            return out
        rows = np.flatnonzero(~direct.reshape(-1))          # the N rows that detour
        flat = out.reshape(-1, 2)
        m = self.cx.shape[-1]
        cx, cy = self.cx.reshape(-1, m)[rows], self.cy.reshape(-1, m)[rows]     # (N, M)
        dist = self.dist.reshape(-1, m)[rows]
        px, py = px.reshape(-1)[rows][:, None], py.reshape(-1)[rows][:, None]
        seen = np.ones(cx.shape, dtype=bool)
        for box in kept:
            seen &= ~_segment_hits(px, py, cx, cy, *(b.reshape(-1)[rows][:, None] for b in box))
        with np.errstate(invalid="ignore"):
            ex, ey = cx - px, cy - py
            via = np.where(seen, np.sqrt(ex * ex + ey * ey) + dist, np.inf)
        via = np.where(np.isnan(via), np.inf, via)
        best = np.argmin(via, axis=-1)[:, None]
        corner = np.stack([np.take_along_axis(cx, best, axis=-1)[:, 0],
                           np.take_along_axis(cy, best, axis=-1)[:, 0]], axis=-1)
        usable = np.isfinite(np.take_along_axis(via, best, axis=-1)[:, 0])
        flat[rows] = np.where(usable[:, None], corner, flat[rows])
        return out


def _segment_hits(ax, ay, bx, by, lx, ly, hx, hy) -> np.ndarray:
    """Whether the segments ``(ax, ay) -> (bx, by)`` pass through the open boxes
    ``(lx, ly)..(hx, hy)`` (slab test; each argument broadcast against the others; a NaN
    box is never hit). Written on the components: reductions over an axis of length 2
    cost more."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dx, dy = bx - ax, by - ay
        x1, x2 = (lx - ax) / dx, (hx - ax) / dx
        y1, y2 = (ly - ay) / dy, (hy - ay) / dy
        near = np.maximum(np.minimum(x1, x2), np.minimum(y1, y2))
        far = np.minimum(np.maximum(x1, x2), np.maximum(y1, y2))
        return (near < far) & (far > 0) & (near < 1)


# --------------------------------------------------------------------------- the wrapper


def _same_values(kept: tuple, params) -> bool:
    """Whether ``params`` still holds exactly the value objects ``kept`` (in order)."""
    current = tuple(params.values()) if params else ()
    return len(kept) == len(current) and all(a is b for a, b in zip(kept, current))


class ObservedEnv(InputEnv):
    """``env`` observed through ``layout``; the layout's per-row parameters are stripped
    before the environment sees its parameters (dynamics, reset, quantities)."""

    def __init__(self, env, layout: ObservationLayout):
        super().__init__(env, layout.feature_names(), layout.obs_dim(env.obs_dim))
        if layout.frame == "goal" and not hasattr(env, "position_action"):
            raise ValueError(f"the goal frame needs displacement actions, which "
                             f"{getattr(env, 'name', 'this environment')} does not have")
        self.layout = layout
        self._graphs: dict = {}       # per parameter mapping: its constants (see _constants)
        self._last: dict = {}         # per mapping, the last _vector call (for the step)
        self.name = env.name
        self.state_dim = env.state_dim
        self.action_dim = env.action_dim
        self.param_names = env.param_names
        self.params = env.params

    def __repr__(self) -> str:
        return f"ObservedEnv({self.env!r}, {self.layout.describe()})"

    def _value(self, params, name: str, states: np.ndarray) -> np.ndarray:
        """Parameter ``name`` shaped ``(..., 1)`` against ``states (..., state_dim)``."""
        if params is not None and name in params:
            value = np.asarray(params[name], dtype=np.float64)
        elif name in self.env.params:
            value = np.asarray(self.env.params[name], dtype=np.float64)
        else:
            raise KeyError(f"observation input {name!r} is missing")
        if value.ndim == 0:
            return np.full(states.shape[:-1] + (1,), float(value))
        value = value.reshape(value.shape + (1,) * (states.ndim - 2))   # (B, 1, ...)
        return np.broadcast_to(value[..., None], states.shape[:-1] + (1,))

    def _boxes(self, params, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The avoided boxes, ``(..., K, 2)`` each (NaN where a slot is empty)."""
        lo, hi = [], []
        for k in range(self.layout.obstacles):
            lo_x, lo_y, hi_x, hi_y = (self._value(params, n, states) for n in _box_names(k))
            lo.append(np.concatenate([lo_x, lo_y], axis=-1))
            hi.append(np.concatenate([hi_x, hi_y], axis=-1))
        shape = states.shape[:-1] + (0, 2)
        return ((np.stack(lo, axis=-2), np.stack(hi, axis=-2)) if lo
                else (np.zeros(shape), np.zeros(shape)))

    def _constants(self, params, states: np.ndarray):
        """The goal ``(..., 2)``, the boxes ``(..., K, 2)``, the clip ``(..., 1)``, the
        detour graph and its :class:`DetourPlan` (or None) of ``params`` against
        ``states``: none of them depends on the
        states' values, so they are kept per mapping and shape (a few at a time; a
        rollout passes the same mapping at every step, a path rollout one per edge)."""
        key = (id(params), states.shape[:-1])
        kept = self._graphs.get(key)
        if kept is not None and kept[0] is params and _same_values(kept[1], params):
            return kept[2]
        current = tuple(params.values()) if params else ()
        goal = np.concatenate([self._value(params, n, states) for n in GOAL], axis=-1)
        lo, hi = self._boxes(params, states)
        clip = self._value(params, CLIP, states)
        graph = (_distinct_detour_graph(goal, lo, hi, self.layout.detour)
                 if self.layout.detour and lo.shape[-2] else None)
        # A rollout step (one state per row) keeps the waypoints' plan too; it is laid out
        # over the rows, so it is not made for a whole trajectory's states.
        plan = (DetourPlan(states.shape[:-1], goal, lo, hi, self.layout.detour, graph)
                if graph is not None and states.ndim == 2 else None)
        if len(self._graphs) >= 16:
            self._graphs.pop(next(iter(self._graphs)))
        values = (goal, lo, hi, clip, graph, plan)
        self._graphs[key] = (params, current, values)
        return values

    def _vector(self, states: np.ndarray, params, keep: bool = True):
        """The position, the (clipped) vector the policy reads, the boxes and (in the goal
        frame) the frame's axes.  ``keep``: the last result per mapping is kept and reused
        for an equal call (a step after its observation, as ``step`` calls it)."""
        if keep:
            last = self._last.get(id(params))
            if (last is not None and last[0] is params and last[1].shape == states.shape
                    and _same_values(last[3], params) and np.array_equal(last[1], states)):
                return last[2]
        pos = np.asarray(self.env.quantities(states, self._strip(params))["position"],
                         dtype=np.float64)
        goal, lo, hi, clip, graph, plan = self._constants(params, states)
        if plan is not None:
            goal = plan.next(pos)
        elif graph is not None:
            goal = waypoints(pos, goal, lo, hi, self.layout.detour, graph)
        vector, axes = self._frame(pos, goal, clip, self.layout.frame == "goal")
        out = (pos, vector, lo, hi, axes)
        if keep:
            if len(self._last) >= 16:
                self._last.pop(next(iter(self._last)))
            self._last[id(params)] = (params, np.array(states, copy=True), out,
                                      tuple(params.values()) if params else ())
        return out

    @classmethod
    def _frame(cls, pos: np.ndarray, goal: np.ndarray, clip, in_frame: bool):
        """The vector from ``pos`` to ``goal`` scaled down to length ``clip`` where longer,
        and (``in_frame``) the goal frame's axes, else ``None``."""
        vector = goal - pos
        vx, vy = vector[..., 0], vector[..., 1]
        length = np.sqrt(vx * vx + vy * vy)[..., None]
        scale = np.where(length > clip, clip / np.maximum(length, 1e-12), 1.0)
        vector = vector * scale
        return vector, (cls._axes(vector) if in_frame else None)

    @staticmethod
    def _axes(vector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The goal frame's unit axes (along ``vector``, and a quarter turn from it); ``(1, 0)``
        along a vector shorter than 1e-9.  Component by component (the same bits as the
        2-vector formulas, without their temporaries)."""
        vx, vy = vector[..., 0], vector[..., 1]
        length = np.sqrt(vx * vx + vy * vy)
        divisor = np.maximum(length, 1e-12)
        long = length > 1e-9
        u = np.empty_like(vector)
        u[..., 0] = np.where(long, vx / divisor, 1.0)
        u[..., 1] = np.where(long, vy / divisor, 0.0)
        v = np.empty_like(vector)
        np.negative(u[..., 1], out=v[..., 0])
        v[..., 1] = u[..., 0]
        return u, v

    def observe(self, states: np.ndarray, params=None) -> np.ndarray:
        return self._observe(np.asarray(states, dtype=np.float64), params, True)[0]

    def observe_frame(self, states: np.ndarray, params=None):
        """``(observe(states, params), axes)``: ``axes`` is what :meth:`native_actions` needs
        for the same states and parameters (the goal frame's; None in the world frame), so a
        rollout step computes the observation's vector once and keeps nothing."""
        return self._observe(np.asarray(states, dtype=np.float64), params, False)

    def _observe(self, states: np.ndarray, params, keep: bool):
        parts: list[np.ndarray] = []
        axes = None
        if self.layout.kind == "env":
            parts.append(self.env.observe(states, self._strip(params)))
        else:
            pos, vector, lo, hi, axes = self._vector(states, params, keep)
            goal_frame = axes is not None
            if goal_frame:
                u, v = axes

                def rotate(x):  # (x . u, x . v), the sums over the two components in order
                    return np.stack([x[..., 0] * u[..., 0] + x[..., 1] * u[..., 1],
                                     x[..., 0] * v[..., 0] + x[..., 1] * v[..., 1]], axis=-1)
            else:
                def rotate(x):
                    return x
            parts.append(rotate(vector))
            for k in range(self.layout.observed_obstacles):
                box_lo, box_hi = lo[..., k, :], hi[..., k, :]
                if goal_frame:  # the nearest point and the centre: both turn with the scene
                    ends = [np.clip(pos, box_lo, box_hi), (box_lo + box_hi) / 2]
                else:           # the corners lo and hi (a box the world frame keeps upright)
                    ends = [box_lo, box_hi]
                corners = [rotate(e - pos) for e in ends]
                parts.append(np.nan_to_num(np.concatenate(corners, axis=-1), nan=0.0))
            if self.layout.state:
                own = self.env.observe(states, self._strip(params))
                parts.append(own[..., list(self.layout.state)])
        for name in self.layout.env_params:
            parts.append(self._value(params, name, states))
        # one part and nothing kept: the part itself (a kept result is never handed out)
        return (parts[0] if len(parts) == 1 and not keep else np.concatenate(parts, axis=-1)), axes

    @property
    def transforms_actions(self) -> bool:
        """Whether policy actions are displacements in the goal frame (see ``native_actions``)."""
        return self.layout.frame == "goal"

    def native_actions(self, states, actions, params=None, axes=None) -> np.ndarray:
        """The environment's own actions for policy ``actions`` read with ``params``
        (in the goal frame: a displacement along the frame's axes, rotated back);
        ``axes``: the frame's, from :meth:`observe_frame` (else computed from ``states``
        and ``params``)."""
        if not self.transforms_actions:
            return actions
        if axes is None:
            axes = self._vector(np.asarray(states, dtype=np.float64), params)[4]
        u, v = axes
        frame_action = getattr(self.env, "frame_action", None)
        if frame_action is not None:   # the environment's own (car2d's)
            return frame_action(actions, u, v)
        return self.env.position_action(frame_displacement(actions, u, v))

    def step(self, states, actions, rng=None, params=None):
        """One step of policy ``actions``, each row read with its own ``params``."""
        return self.env.step(states, self.native_actions(states, actions, params), rng,
                             self._strip(params))

    def step_native(self, states, actions, rng=None, params=None):
        """One step of the environment's own ``actions`` (already ``native_actions``)."""
        return self.env.step(states, actions, rng, self._strip(params))


# --------------------------------------------------------------------------- base3's input

#: The name under which the (normalised) instance index travels with the
#: environment parameters to :class:`IndexedEnv` (never an environment's own name).
INDEX_PARAM = "__instance_index__"


class IndexedEnv(InputEnv):
    """An environment whose observations carry one more column: the instance index.

    ``observe(states, params)`` returns the wrapped environment's observation
    followed by ``params[INDEX_PARAM]`` (a scalar, or one value per row), the
    normalised index ``i / scale``. Every other method strips ``INDEX_PARAM``
    and delegates, so dynamics, predicates and quantities are the wrapped
    environment's own; attributes not defined here are the wrapped one's.
    """

    def __init__(self, env):
        super().__init__(env, (INDEX_PARAM,), int(env.obs_dim) + 1)

    def __repr__(self) -> str:
        return f"IndexedEnv({self.env!r})"

    @staticmethod
    def _split(params):
        if not params or INDEX_PARAM not in params:
            raise ValueError(f"IndexedEnv needs the instance index as the parameter {INDEX_PARAM!r}")
        rest = {k: v for k, v in params.items() if k != INDEX_PARAM}
        return params[INDEX_PARAM], (rest or None)

    def observe(self, states: np.ndarray, params=None) -> np.ndarray:
        index, rest = self._split(params)
        obs = np.asarray(self.env.observe(states, rest), dtype=np.float64)
        index = np.asarray(index, dtype=np.float64)
        # a scalar, or one value per row: (B,) against obs (B, ..., obs_dim)
        index = index.reshape(index.shape + (1,) * (obs.ndim - index.ndim))
        column = np.broadcast_to(index, obs.shape[:-1] + (1,))
        return np.concatenate([obs, column], axis=-1)
