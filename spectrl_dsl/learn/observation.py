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

The numbers of instance ``i`` travel with its rows as extra per-row
parameters (:func:`edge_features`, names starting with ``__``), the same way
instance parameters do; :class:`ObservedEnv` wraps the environment, strips
them before the dynamics, and computes the observation from them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from spectrl_dsl.envs.base import InputEnv
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, Pred

__all__ = ["ObservationLayout", "ObservedEnv", "target_point", "avoided_boxes", "plan_layout",
           "edge_features", "goal_clip"]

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

    def __post_init__(self) -> None:
        if self.kind not in ("relative", "env"):
            raise ValueError(f"observation layout kind must be 'relative' or 'env', got {self.kind!r}")
        if int(self.obstacles) != self.obstacles or self.obstacles < 0:
            raise ValueError(f"obstacle slots must be an integer >= 0, got {self.obstacles!r}")
        if self.kind == "env" and self.obstacles:
            raise ValueError("an 'env' layout has no obstacle slots")
        object.__setattr__(self, "env_params", tuple(str(n) for n in self.env_params))

    def feature_names(self) -> tuple[str, ...]:
        """The per-row parameters :class:`ObservedEnv` reads (besides ``env_params``)."""
        if self.kind == "env":
            return ()
        names: list[str] = [*GOAL, CLIP]
        for k in range(self.obstacles):
            names.extend(_box_names(k))
        return tuple(names)

    def obs_dim(self, env_obs_dim: int) -> int:
        base = 2 + 4 * self.obstacles if self.kind == "relative" else env_obs_dim
        return base + len(self.env_params)

    def describe(self) -> str:
        if self.kind == "env":
            extra = f" + {', '.join(self.env_params)}" if self.env_params else ""
            return f"env observation{extra}"
        parts = ["goal vector"]
        if self.obstacles:
            parts.append(f"{self.obstacles} obstacle box{'es' if self.obstacles > 1 else ''}")
        parts.extend(self.env_params)
        return " + ".join(parts)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "obstacles": self.obstacles, "env_params": list(self.env_params),
                "description": self.describe()}

    @classmethod
    def from_dict(cls, data: Mapping) -> "ObservationLayout":
        return cls(str(data["kind"]), int(data.get("obstacles", 0)),
                   tuple(str(n) for n in data.get("env_params", ())))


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
                varying_params: Sequence[str]) -> ObservationLayout:
    """The layout for ``env`` and the edges ``keys`` of the (training) ``instances``:
    ``relative`` when the environment has a position and every edge's target a centre in
    every instance, with as many obstacle slots as the most an edge avoids; else ``env``."""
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
            return ObservationLayout("relative", most, tuple(varying_params))
    return ObservationLayout("env", 0, tuple(varying_params))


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


# --------------------------------------------------------------------------- the wrapper


class ObservedEnv(InputEnv):
    """``env`` observed through ``layout``; the layout's per-row parameters are stripped
    before the environment sees its parameters (dynamics, reset, quantities)."""

    def __init__(self, env, layout: ObservationLayout):
        super().__init__(env, layout.feature_names(), layout.obs_dim(env.obs_dim))
        self.layout = layout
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

    def observe(self, states: np.ndarray, params=None) -> np.ndarray:
        states = np.asarray(states, dtype=np.float64)
        inner = self._strip(params)
        parts: list[np.ndarray] = []
        if self.layout.kind == "env":
            parts.append(self.env.observe(states, inner))
        else:
            pos = np.asarray(self.env.quantities(states, inner)["position"], dtype=np.float64)
            goal = np.concatenate([self._value(params, n, states) for n in GOAL], axis=-1)
            vector = goal - pos
            clip = self._value(params, CLIP, states)
            length = np.linalg.norm(vector, axis=-1, keepdims=True)
            scale = np.where(length > clip, clip / np.maximum(length, 1e-12), 1.0)
            parts.append(vector * scale)
            for k in range(self.layout.obstacles):
                lo_x, lo_y, hi_x, hi_y = (self._value(params, n, states) for n in _box_names(k))
                corners = np.concatenate([lo_x - pos[..., :1], lo_y - pos[..., 1:],
                                          hi_x - pos[..., :1], hi_y - pos[..., 1:]], axis=-1)
                parts.append(np.nan_to_num(corners, nan=0.0))
        for name in self.layout.env_params:
            parts.append(self._value(params, name, states))
        return np.concatenate(parts, axis=-1)
