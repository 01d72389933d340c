"""Which rollouts cannot succeed: a reachability bound, exact and cheap.

A path rollout succeeds only if each target along its path holds at some state
``s_t`` with ``t <= T`` (the test horizon): every SPECTRL task is a sequence of
achieve-steps (docs/language.md).  An environment that bounds how far its position
can move in one step, ``env.position_step_bound(params)`` (per axis, for every
action and every draw of its noise; car2d: ``|max_speed| + |noise|``), bounds
where a rollout can be after ``t`` steps: inside the box ``s_0 +- t * b``.  A
target whose positive region lies in a box (:func:`target_box`: ``reach`` and
``inside`` atoms, and ``and``/``or`` of them) that no start state's box meets is
reached by no rollout, so the success probability is exactly 0 and the rollouts
need not run: ``spectrl eval`` of 10,000 instances of a task whose goal moves away
rolls out only those within reach (``generator/batched.py``; ``--rollout-all``
rolls them all out, with the same results).

The boxes are widened by a relative margin of 1e-6, far more than the rounding of
``T`` float64 steps, so the bound never claims a rollout fails that would succeed.
An environment without ``position_step_bound`` (the arm, the pendulums, gymnasium
adapters), or a target over another quantity (an angle, an observation) or
unbounded (``avoid``, ``true``) is never decided here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, Pred

__all__ = ["target_box", "out_of_reach", "MARGIN"]

#: Relative widening of every reachable box (see the module docstring).
MARGIN = 1e-6

Interval = tuple[np.ndarray, np.ndarray]   # (lo, hi), each (dim,)


def _region_box(region) -> Interval | None:
    if isinstance(region, Box):
        return np.asarray(region.lo, dtype=np.float64), np.asarray(region.hi, dtype=np.float64)
    if isinstance(region, Ball):
        c = np.asarray(region.center, dtype=np.float64)
        r = abs(float(region.radius))
        return c - r, c + r
    return None


def target_box(pred: Pred) -> Interval | None:
    """A box ``(lo, hi)`` holding every position where ``pred``'s robustness is positive,
    or None where there is none (a predicate over another quantity, or an unbounded
    region such as ``avoid``)."""
    if isinstance(pred, Atom):
        if pred.kind == "reach":
            target, eps = pred.arg("target"), pred.arg("eps")
            if isinstance(target, (Box, Ball)):
                return _region_box(target)
            if eps is None:
                return None
            c = np.asarray(target, dtype=np.float64)
            return c - abs(float(eps)), c + abs(float(eps))
        if pred.kind == "inside":
            return _region_box(pred.arg("region"))
        return None
    if isinstance(pred, AndP):   # both must hold: either box bounds it
        left, right = target_box(pred.left), target_box(pred.right)
        if left is None or right is None:
            return left if right is None else right
        if left[0].shape != right[0].shape:
            return None
        return np.maximum(left[0], right[0]), np.minimum(left[1], right[1])
    if isinstance(pred, OrP):    # either may hold: the box around both
        left, right = target_box(pred.left), target_box(pred.right)
        if left is None or right is None or left[0].shape != right[0].shape:
            return None
        return np.minimum(left[0], right[0]), np.maximum(left[1], right[1])
    return None


def out_of_reach(env, starts: np.ndarray, targets: Sequence[Pred], params: Mapping | None,
                 horizon: int) -> bool:
    """Whether no rollout of ``horizon`` steps from any of ``starts (R, state_dim)`` can
    satisfy every one of ``targets`` (a path's, in order): True only when that is certain
    (see the module docstring); False where the bound does not apply."""
    bound = getattr(env, "position_step_bound", None)
    if bound is None or not len(starts):
        return False
    step = np.asarray(bound(params), dtype=np.float64)
    pos = np.asarray(env.quantities(np.asarray(starts, dtype=np.float64), params)["position"],
                     dtype=np.float64)
    if pos.ndim != 2 or not np.all(np.isfinite(step)) or not np.all(np.isfinite(pos)):
        return False
    reach = horizon * step
    widen = MARGIN * (1.0 + np.abs(pos).max() + np.abs(reach).max())
    lo, hi = pos - reach - widen, pos + reach + widen       # (R, dim): where each row can be
    for target in targets:
        box = target_box(target)
        if box is None or box[0].shape != (pos.shape[1],):
            continue
        t_lo, t_hi = box
        if not (np.all(np.isfinite(t_lo)) and np.all(np.isfinite(t_hi))):
            continue
        meets = np.all((lo <= t_hi) & (hi >= t_lo), axis=1)
        if not meets.any():
            return True
    return False
