"""Trajectory monitors: SPECTRL specifications and abstract-graph paths, batched.

Spec monitor.  A trajectory ``zeta = s_0 ... s_t`` (``t + 1`` states; the
quantities have shape (B, t + 1, ...)) and ``zeta[a:b]`` is ``s_a ... s_b``,
both ends included.  The paper's finite-trace semantics, on a segment [a, b]:

    achieve p        exists a <= k <= b with s_k |= p
    phi ensuring p   zeta[a:b] |= phi and s_k |= p for every a <= k <= b
    phi1 ; phi2      exists a <= i < b with zeta[a:i] |= phi1 and zeta[i+1:b] |= phi2
    phi1 or phi2     either holds

(``;`` splits into two disjoint, non-empty segments: phi2 starts on the state
after the one where phi1 ends.)  The quantitative value replaces exists/every
by max/min and and/or by min/max: achieve = max_k r_k, ensuring =
min(value(phi), min_k r_k), seq = max over splits of min(left, right), or =
max; a ``;`` with no split (a one-state segment) has value -inf.  The value is
> 0 exactly when the trajectory satisfies the spec.  Predicate robustness is
computed once on the whole trajectory (so ``hold_angle`` history may reach
back before a segment's start).

Dynamic programming over the time axis, vectorised over the batch: each
sub-spec is tabulated only on the segments its position in the formula needs
(start fixed at 0, end fixed at t, or both free), which makes the usual
left- or right-nested ``;`` chains O(B t^2); a ``;`` with both ends free costs
O(B t^3).

Path monitor.  :func:`monitor_path` judges a rollout of a path policy
(REFERENCE section 1, the paper's appendix "Abstract Graph"): edge z's policy
runs from switch time ``k_z`` (``k_0 = 0``) until the first state satisfying
its target, ``k_{z+1} = min{k >= k_z : target_z}`` for the first edge and
``min{k > k_z}`` after, which is where the path policy switches; every state
of ``zeta[k_z : k_{z+1}]`` must satisfy the edge's safety, and every state of
``zeta[k_last : t]`` the final vertex's safety.  A safety given as a tuple
``(c_1, ..., c_m)`` (the constraint list of an edge created by ``;``) means
the segment reads as ``c_1* c_2* ... c_m*``: each state satisfies the current
constraint, which may only move forward.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np

from spectrl_dsl.envs.predicates import holds, robustness
from spectrl_dsl.values import Pred, SAchieve, SChoice, SEnsuring, SpecV, SSeq, TrueP

__all__ = [
    "MonitorError",
    "SpecResult",
    "monitor_spec",
    "spec_value",
    "PathEdge",
    "PathResult",
    "monitor_path",
]

Quantities = Mapping[str, np.ndarray]
Safety = Union[Pred, tuple[Pred, ...]]

NEG = -np.inf

# Anchoring of a sub-spec's segments: (start fixed at 0?, end fixed at t?).
BOTH, START, END, FREE = (True, True), (True, False), (False, True), (False, False)


class MonitorError(ValueError):
    """A spec or path the monitor cannot evaluate."""


@dataclass(frozen=True)
class SpecResult:
    """Per trajectory: satisfied (B,) bool and quantitative value (B,) float."""

    satisfied: np.ndarray
    value: np.ndarray


class _Ctx:
    def __init__(self, q: Quantities):
        self.q = q
        self._r: dict[Pred, np.ndarray] = {}

    def r(self, pred: Pred) -> np.ndarray:
        if pred not in self._r:
            self._r[pred] = np.asarray(robustness(pred, self.q), dtype=np.float64)
        return self._r[pred]


def _range(r: np.ndarray, mode, ufunc) -> np.ndarray:
    """max/min (``ufunc``) of r over the segments of ``mode``."""
    if mode == BOTH:
        return ufunc.reduce(r, axis=1)
    if mode == START:
        return ufunc.accumulate(r, axis=1)
    if mode == END:
        return ufunc.accumulate(r[:, ::-1], axis=1)[:, ::-1]
    B, N = r.shape
    out = np.full((B, N, N), NEG)
    for a in range(N):  # over start times, vectorised over rows and ends
        out[:, a, a:] = ufunc.accumulate(r[:, a:], axis=1)
    return out


def _achieve(spec: SAchieve, ctx: _Ctx, mode):
    return _range(ctx.r(spec.pred), mode, np.maximum)


def _ensuring(spec: SEnsuring, ctx: _Ctx, mode):
    return np.minimum(_eval(spec.spec, ctx, mode), _range(ctx.r(spec.pred), mode, np.minimum))


def _choice(spec: SChoice, ctx: _Ctx, mode):
    return np.maximum(_eval(spec.left, ctx, mode), _eval(spec.right, ctx, mode))


def _seq(spec: SSeq, ctx: _Ctx, mode):
    start_fixed, end_fixed = mode
    left = _eval(spec.left, ctx, (start_fixed, False))
    right = _eval(spec.right, ctx, (False, end_fixed))
    B, N = left.shape[0], left.shape[1]
    if mode == BOTH:  # left (B, N) over i, right (B, N) over start
        if N < 2:
            return np.full(B, NEG)
        return np.minimum(left[:, :-1], right[:, 1:]).max(axis=1)
    if mode == START:  # left[i], right[a, b] -> V[b] = max_{i<b} min(left[i], right[i+1, b])
        if N < 2:
            return np.full((B, N), NEG)
        return np.minimum(left[:, :-1, None], right[:, 1:, :]).max(axis=1)
    if mode == END:  # left[a, i], right[a'] -> V[a] = max_i min(left[a, i], right[i+1])
        if N < 2:
            return np.full((B, N), NEG)
        return np.minimum(left[:, :, :-1], right[:, None, 1:]).max(axis=2)
    out = np.full((B, N, N), NEG)
    for i in range(N - 1):  # over split points, vectorised over rows and segments
        np.maximum(out, np.minimum(left[:, :, i, None], right[:, None, i + 1, :]), out=out)
    return out


_SPECS = {SAchieve: _achieve, SEnsuring: _ensuring, SSeq: _seq, SChoice: _choice}


def _eval(spec: SpecV, ctx: _Ctx, mode):
    try:
        fn = _SPECS[type(spec)]
    except KeyError:
        raise MonitorError(f"not a specification: {spec!r}") from None
    return fn(spec, ctx, mode)


def spec_value(spec: SpecV, q: Quantities) -> np.ndarray:
    """Quantitative value (B,) of ``spec`` on trajectories (quantities (B, t+1, ...))."""
    return _eval(spec, _Ctx(q), BOTH)


def monitor_spec(spec: SpecV, q: Quantities) -> SpecResult:
    """Satisfaction and quantitative value of ``spec`` on a batch of trajectories."""
    value = spec_value(spec, q)
    return SpecResult(satisfied=value > 0, value=value)


# ----------------------------------------------------------------- paths


@dataclass(frozen=True)
class PathEdge:
    """One edge of a path: the target vertex's region predicate and the edge's safety."""

    target: Pred
    safety: Safety = TrueP()


@dataclass(frozen=True)
class PathResult:
    """``success`` (B,) bool; ``switch_times`` (B, len(path)) with -1 where the edge
    was not completed; ``progress`` (B,) edges completed safely."""

    success: np.ndarray
    switch_times: np.ndarray
    progress: np.ndarray


def _safe_on(safety: Safety, q: Quantities, a: np.ndarray, b: np.ndarray, ok_cache) -> np.ndarray:
    """Whether every state of segment [a, b] (per row) satisfies ``safety``."""
    constraints = safety if isinstance(safety, tuple) else (safety,)
    oks = []
    for c in constraints:
        if c not in ok_cache:
            ok_cache[c] = holds(c, q)
        oks.append(ok_cache[c])
    B, N = oks[0].shape
    rows = np.arange(B)
    if len(oks) == 1:
        bad = np.concatenate([np.zeros((B, 1), dtype=np.int64),
                              np.cumsum(~oks[0], axis=1)], axis=1)
        return bad[rows, b + 1] - bad[rows, a] == 0
    ok = np.stack(oks, axis=2)  # (B, N, m)
    m = ok.shape[2]
    level = np.zeros(B, dtype=np.int64)
    fine = np.ones(B, dtype=bool)
    ranks = np.arange(m)
    for t in range(N):  # greedy: stay on the lowest constraint that still holds
        active = (a <= t) & (t <= b)
        allowed = ok[:, t, :] & (ranks[None, :] >= level[:, None])
        has = allowed.any(axis=1)
        fine &= ~active | has
        level = np.where(active & has, allowed.argmax(axis=1), level)
    return fine


def monitor_path(q: Quantities, path: Sequence[PathEdge],
                 final_safety: Safety = TrueP()) -> PathResult:
    """Judge path-policy rollouts (quantities (B, t+1, ...)) along ``path``."""
    if not path:
        raise MonitorError("a path needs at least one edge")
    cache: dict[Pred, np.ndarray] = {}
    first = holds(path[0].target, q)
    B, N = first.shape
    times = np.arange(N)
    start = np.zeros(B, dtype=np.int64)
    alive = np.ones(B, dtype=bool)
    switch = np.full((B, len(path)), -1, dtype=np.int64)
    for z, edge in enumerate(path):
        hit = first if z == 0 else holds(edge.target, q)
        low = start if z == 0 else start + 1
        cand = hit & (times[None, :] >= low[:, None])
        reached = cand.any(axis=1)
        k = np.where(reached, cand.argmax(axis=1), N - 1)
        alive &= reached & _safe_on(edge.safety, q, start, k, cache)
        switch[:, z] = np.where(alive, k, -1)
        start = np.where(alive, k, start)
    progress = (switch >= 0).sum(axis=1)
    success = alive & _safe_on(final_safety, q, start, np.full(B, N - 1), cache)
    return PathResult(success=success, switch_times=switch, progress=progress)
