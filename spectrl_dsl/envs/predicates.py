"""Predicates on batches of trajectories: boolean and quantitative (robustness).

A predicate's *robustness* is a real number that is > 0 exactly when the
predicate holds.  Predicates are evaluated on trajectories of environment
quantities (``{"position": (B, T, 2), "pole_angle": (B, T), ...}``, what
``env.quantities`` returns for states of shape (B, T, state_dim)) and give a
(B, T) array; most are pointwise, ``hold_angle`` looks back ``steps`` states.

Formulas (``d`` Euclidean distance, ``wrap(x) = (x + pi) mod 2 pi - pi``):

    reach(target, eps)   eps - ||pos - target||         (target a point)
    reach(ball)          radius - ||pos - center||      (reach(box) = inside(box))
    inside(box)          min over axes of min(pos - lo, hi - pos)
    inside(ball)         radius - ||pos - center||
    avoid(box)           d(pos, box) outside, -inside(box) inside
    avoid(ball)          ||pos - center|| - radius
    hold_angle(t, e, k)  min over the last k states of e - |wrap(pole_angle - t)|;
                         the first k - 1 states (too little history) give
                         min(that, 0): never satisfied
    reach_angle(t, e)    e - |wrap(angle - t)|
    tip_above(h)         tip_height - h
    above(dim, v)        obs[dim] - v
    below(dim, v)        v - obs[dim]
    true                 1.0
    p and q / p or q     min / max

Dispatch is by table: ``ATOMS[kind]`` for atoms, ``_NODES[type]`` for the
connectives; :func:`register_atom` adds a kind.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, Pred, TrueP

__all__ = [
    "PredicateError",
    "ATOMS",
    "register_atom",
    "robustness",
    "holds",
    "robustness_states",
    "holds_states",
    "quantities_needed",
    "history_needed",
]

Quantities = Mapping[str, np.ndarray]
AtomFn = Callable[[Atom, Quantities], np.ndarray]

#: Robustness of ``true`` (finite on purpose: it enters mins and rewards).
TRUE_ROBUSTNESS = 1.0


class PredicateError(ValueError):
    """A predicate that cannot be evaluated (unknown kind, missing quantity, bad args)."""


ATOMS: dict[str, AtomFn] = {}
_NEEDS: dict[str, str] = {}


def register_atom(kind: str, needs: str) -> Callable[[AtomFn], AtomFn]:
    """Register the robustness function of atom ``kind`` reading quantity ``needs``."""
    def deco(fn: AtomFn) -> AtomFn:
        ATOMS[kind] = fn
        _NEEDS[kind] = needs
        return fn
    return deco


def _get(q: Quantities, name: str, kind: str) -> np.ndarray:
    try:
        return np.asarray(q[name], dtype=np.float64)
    except KeyError:
        raise PredicateError(f"predicate {kind!r} reads {name!r}, which this environment "
                             f"does not provide (it has {sorted(q)})") from None


def _wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


# ----------------------------------------------------------------- regions


# The region formulas work on the components of ``pos`` (``pos[..., d]``, two of them for
# every built-in environment) rather than reducing over a last axis of length 2: numpy's
# reductions over a short last axis cost ~3x the elementwise operations they replace.
# The arithmetic is the reductions' own, bit for bit: ``min`` over the axis is
# ``minimum(minimum(a0, a1), a2)...``, and ``sum`` (``add.reduce``, pairwise only from 8
# terms on) is ``(a0 + a1) + a2 ...``; so is ``np.linalg.norm``, ``sqrt(sum(x * x))``.


def _sum(terms):
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def _norm(diffs):
    """``sqrt(d0^2 + d1^2 + ...)``: ``np.linalg.norm(..., axis=-1)`` of the components."""
    if len(diffs) > 8:  # numpy sums pairwise from 8 terms on
        return np.linalg.norm(np.stack(diffs, axis=-1), axis=-1)
    return np.sqrt(_sum([d * d for d in diffs]))


def _inside_box(pos, box: Box):
    lo = np.asarray(box.lo, dtype=np.float64)
    hi = np.asarray(box.hi, dtype=np.float64)
    out = None
    for d in range(pos.shape[-1]):
        p = pos[..., d]
        margin = np.minimum(p - lo[..., d], hi[..., d] - p)
        out = margin if out is None else np.minimum(out, margin)
    return out


def _outside_box(pos, box: Box):
    lo = np.asarray(box.lo, dtype=np.float64)
    hi = np.asarray(box.hi, dtype=np.float64)
    gaps = []
    for d in range(pos.shape[-1]):
        p = pos[..., d]
        gaps.append(np.maximum(np.maximum(lo[..., d] - p, p - hi[..., d]), 0.0))
    outside = _norm(gaps)
    return np.where(outside > 0, outside, -_inside_box(pos, box))


def _ball_margin(pos, ball: Ball):
    center = np.asarray(ball.center, dtype=np.float64)
    return ball.radius - _norm([pos[..., d] - center[..., d] for d in range(pos.shape[-1])])


_INSIDE = {Box: _inside_box, Ball: _ball_margin}
_AVOID = {Box: _outside_box, Ball: lambda pos, ball: -_ball_margin(pos, ball)}


def _region_fn(table, region, kind):
    try:
        return table[type(region)]
    except KeyError:
        raise PredicateError(f"{kind}: not a region: {region!r}") from None


# ----------------------------------------------------------------- atoms


@register_atom("reach", needs="position")
def _reach(atom: Atom, q: Quantities) -> np.ndarray:
    pos = _get(q, "position", "reach")
    target, eps = atom.arg("target"), atom.arg("eps")
    if isinstance(target, (Box, Ball)):
        if eps is not None and isinstance(target, Box):
            raise PredicateError("reach(box) takes no eps")
        if isinstance(target, Ball) and eps is not None:
            raise PredicateError("reach(ball) takes no eps: the ball's radius is the tolerance")
        return _INSIDE[type(target)](pos, target)
    if eps is None:
        raise PredicateError("reach(point) needs eps")
    target = np.asarray(target, dtype=np.float64)
    return float(eps) - _norm([pos[..., d] - target[..., d] for d in range(pos.shape[-1])])


@register_atom("inside", needs="position")
def _inside(atom: Atom, q: Quantities) -> np.ndarray:
    region = atom.arg("region")
    return _region_fn(_INSIDE, region, "inside")(_get(q, "position", "inside"), region)


@register_atom("avoid", needs="position")
def _avoid(atom: Atom, q: Quantities) -> np.ndarray:
    region = atom.arg("region")
    return _region_fn(_AVOID, region, "avoid")(_get(q, "position", "avoid"), region)


def _window_min(x: np.ndarray, k: int) -> np.ndarray:
    """``out[..., t] = min(x[..., max(0, t-k+1) : t+1])`` along the last axis."""
    T = x.shape[-1]
    k = max(1, min(int(k), T))
    out = x.copy()
    for j in range(1, k):  # loop over the window length (time), vectorised over rows
        np.minimum(out[..., j:], x[..., :-j], out=out[..., j:])
    return out


@register_atom("hold_angle", needs="pole_angle")
def _hold_angle(atom: Atom, q: Quantities) -> np.ndarray:
    angle = _get(q, "pole_angle", "hold_angle")
    target, eps = float(atom.arg("target")), float(atom.arg("eps"))
    steps = int(atom.arg("steps"))
    if steps < 1:
        raise PredicateError(f"hold_angle needs steps >= 1, got {steps}")
    r = eps - np.abs(_wrap(angle - target))
    held = _window_min(r, steps)
    if steps > 1:
        held[..., : steps - 1] = np.minimum(held[..., : steps - 1], 0.0)
    return held


@register_atom("reach_angle", needs="angle")
def _reach_angle(atom: Atom, q: Quantities) -> np.ndarray:
    angle = _get(q, "angle", "reach_angle")
    return float(atom.arg("eps")) - np.abs(_wrap(angle - float(atom.arg("target"))))


@register_atom("tip_above", needs="tip_height")
def _tip_above(atom: Atom, q: Quantities) -> np.ndarray:
    return _get(q, "tip_height", "tip_above") - float(atom.arg("height"))


def _obs_dim(atom: Atom, q: Quantities, kind: str) -> np.ndarray:
    obs = _get(q, "obs", kind)
    dim = int(atom.arg("dim"))
    if not 0 <= dim < obs.shape[-1]:
        raise PredicateError(f"{kind}: obs has {obs.shape[-1]} components, dim {dim} is out of range")
    return obs[..., dim]


@register_atom("above", needs="obs")
def _above(atom: Atom, q: Quantities) -> np.ndarray:
    return _obs_dim(atom, q, "above") - float(atom.arg("value"))


@register_atom("below", needs="obs")
def _below(atom: Atom, q: Quantities) -> np.ndarray:
    return float(atom.arg("value")) - _obs_dim(atom, q, "below")


# ----------------------------------------------------------------- connectives


def _shape_bt(q: Quantities) -> tuple[int, ...]:
    obs = q.get("obs")
    if obs is None:
        raise PredicateError("quantities need 'obs' to know the batch shape")
    return np.shape(obs)[:-1]


def _atom(pred: Atom, q: Quantities) -> np.ndarray:
    try:
        fn = ATOMS[pred.kind]
    except KeyError:
        raise PredicateError(f"unknown predicate kind {pred.kind!r} "
                             f"(known: {', '.join(sorted(ATOMS))})") from None
    return np.broadcast_to(fn(pred, q), _shape_bt(q))


_NODES: dict[type, Callable[[Pred, Quantities], np.ndarray]] = {
    Atom: _atom,
    TrueP: lambda p, q: np.full(_shape_bt(q), TRUE_ROBUSTNESS),
    AndP: lambda p, q: np.minimum(robustness(p.left, q), robustness(p.right, q)),
    OrP: lambda p, q: np.maximum(robustness(p.left, q), robustness(p.right, q)),
}


def robustness(pred: Pred, q: Quantities) -> np.ndarray:
    """Robustness of ``pred`` on trajectories: quantities (B, T, ...) -> (B, T)."""
    try:
        fn = _NODES[type(pred)]
    except KeyError:
        raise PredicateError(f"not a predicate: {pred!r}") from None
    return fn(pred, q)


def holds(pred: Pred, q: Quantities) -> np.ndarray:
    """Boolean (B, T): robustness > 0."""
    return robustness(pred, q) > 0


def _as_trajectory(q: Quantities) -> dict[str, np.ndarray]:
    obs = np.asarray(q["obs"])
    lead = obs.ndim - 1
    return {k: np.expand_dims(np.asarray(v), axis=lead) for k, v in q.items()}


def robustness_states(pred: Pred, q: Quantities) -> np.ndarray:
    """Robustness on single states: quantities (B, ...) -> (B,).

    A one-state trajectory: ``hold_angle`` with ``steps > 1`` is never satisfied here.
    """
    return robustness(pred, _as_trajectory(q))[..., 0]


def holds_states(pred: Pred, q: Quantities) -> np.ndarray:
    """Boolean (B,) on single states."""
    return robustness_states(pred, q) > 0


def _walk(pred: Pred):
    stack = [pred]
    while stack:
        p = stack.pop()
        if isinstance(p, (AndP, OrP)):
            stack.extend((p.left, p.right))
        else:
            yield p


def quantities_needed(pred: Pred) -> set[str]:
    """The environment quantities ``pred`` reads (besides ``obs``)."""
    return {_NEEDS.get(p.kind, "obs") for p in _walk(pred) if isinstance(p, Atom)}


def history_needed(pred: Pred) -> int:
    """How many of the latest states determine ``pred``'s value now (>= 1)."""
    k = 1
    for p in _walk(pred):
        if isinstance(p, Atom) and p.kind == "hold_angle":
            k = max(k, int(p.arg("steps")))
    return k
