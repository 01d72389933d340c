"""Batched rollouts of edge policies and path policies through the batched environments.

Everything here runs as array operations over *rows*; the only Python loop is
over time steps. A batch of edge rollouts has ``C`` parameter vectors (ARS
candidates, or candidates x instances after a kappa unroll), each run from
``R`` start states: ``B = C * R`` rows, row ``c * R + r``. Every row knows its
instance (``row_instance``), which selects

* its environment parameters (per-row arrays: instances with different
  masses or pole lengths share one batch),
* its start state (drawn from that instance's start-state pool),
* its predicates: the target and safety of instance ``i`` differ from those of
  instance ``j`` only in their numbers, so :class:`StackedPred` evaluates the
  predicates of all instances at once, gathering each atom's arguments per row.

Edge reward and success (docs/algorithm.md, "Algorithm 1 over the IR"), for a
rollout ``s_0 .. s_T`` (``T`` = the training horizon) with target robustness
``r_t`` and ``safe_t`` = the safety constraint held at every state ``s_0 .. s_t``:

* the target is *reached* at ``t* = min{t : r_t > 0 and safe_t}`` (``t >= 1``,
  or ``t >= 0`` on edges out of the initial vertex, as the path monitor reads
  the first switch); the edge *succeeds* iff it is reached within the horizon;
* per step ``v_t = r_{t*}`` once reached (the path policy has switched: the
  value is frozen), else ``r_t`` while safe, else ``min(r_t, -1) - c`` with
  ``c`` the learn setting ``safety_penalty`` (``c = 0`` is DiRL's sticky safety
  penalty);
* reward = mean of ``v_1 .. v_T``: closer is better, reaching sooner is better,
  leaving the safe set costs at least ``1 + c`` per remaining step.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import torch

from spectrl_dsl.envs import predicates as P
from spectrl_dsl.envs.base import BatchedEnv, PreDrawnNoise
from spectrl_dsl.learn.policy import PolicyShape, PreparedPolicy
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, Pred

__all__ = [
    "StackedPred",
    "StartPool",
    "RowParams",
    "EdgeRollouts",
    "edge_reward",
    "rollout_edge",
    "PathRollouts",
    "rollout_path",
    "torch_threads",
]

#: Intra-op threads for training and evaluation (docs/algorithm.md, "Threads").
TORCH_THREADS = 1


@contextlib.contextmanager
def torch_threads(n: int = TORCH_THREADS) -> Iterator[None]:
    """Run with ``n`` torch intra-op threads, restoring the previous number after.

    The matrices of a rollout step are small (61 x 6 x 5 rows of width 30):
    with one thread a kappa-ARS evaluation took 21-43 ms on the 2-core machine,
    with two 650 ms while another process was busy (the worker threads spin and
    oversubscribe the cores). One thread also fixes the order of every
    floating-point reduction, which keeps artifacts byte-identical.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)

Quantities = Mapping[str, np.ndarray]


# --------------------------------------------------------------------------- stacked predicates


class StackedPred:
    """The predicates ``preds[0..n-1]`` of ``n`` instances, evaluated in one pass.

    ``robustness(q, row_instance)`` takes quantities ``(B, T, ...)`` and the
    instance index (0..n-1, a position in ``preds``) of every row, and returns
    ``(B, T)``: row ``b`` gets the robustness of ``preds[row_instance[b]]``.
    Instances share the predicate's structure (the IR's lemma: only numbers
    change), so each atom becomes one vectorised formula whose arguments are
    gathered per row. Where the structures differ, or for an atom kind with no
    stacked formula (one registered by a plugin), the rows are evaluated per
    distinct predicate with ``envs.predicates.robustness`` (the reference the
    stacked formulas are tested against).

    ``cache``: a dict shared by the calls on the same quantities and rows (an edge's
    target and its safety, which usually repeats the target's ``avoid``): each atom
    (stacked over the instances) is then computed once.
    """

    def __init__(self, preds: Sequence[Pred]):
        self.preds = tuple(preds)
        if not self.preds:
            raise ValueError("StackedPred needs at least one predicate")
        self._fn = _stack(self.preds)

    def robustness(self, q: Quantities, row_instance: np.ndarray,
                   cache: dict | None = None) -> np.ndarray:
        row_instance = np.asarray(row_instance, dtype=np.int64)
        return np.asarray(self._fn(q, row_instance, cache), dtype=np.float64)

    def holds(self, q: Quantities, row_instance: np.ndarray, cache: dict | None = None) -> np.ndarray:
        return self.robustness(q, row_instance, cache) > 0


class _Key:
    """A cache key for stacked predicates: the predicates, hashed once."""

    __slots__ = ("value", "_hash")

    def __init__(self, value):
        self.value, self._hash = value, hash(value)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other) -> bool:
        return self is other or (isinstance(other, _Key) and self._hash == other._hash
                                 and self.value == other.value)


def _memo(key, fn):
    """``fn(q, rows)`` as a node ``(q, rows, cache)``, computed once per cache."""
    key = _Key(key)

    def node(q, rows, cache):
        if cache is None:
            return fn(q, rows)
        value = cache.get(key)
        if value is None:
            value = cache[key] = fn(q, rows)
        return value
    return node


def _shape_bt(q: Quantities) -> tuple[int, ...]:
    return np.shape(q["obs"])[:-1]


def _per_row(values, rows: np.ndarray, ndim_extra: int = 0) -> np.ndarray:
    """Per-instance arguments ``(n, ...)`` gathered to rows ``(B, 1, ...)`` (time axis 1)."""
    arr = np.asarray(values, dtype=np.float64)[rows]
    return arr.reshape(arr.shape[0], 1, *arr.shape[1:])


def _fallback(preds: tuple[Pred, ...]):
    distinct: dict[Pred, list[int]] = {}
    for k, p in enumerate(preds):
        distinct.setdefault(p, []).append(k)

    def fn(q, rows):
        out = np.empty(_shape_bt(q), dtype=np.float64)
        for pred, members in distinct.items():  # over distinct predicates, not states
            mask = np.isin(rows, members)
            if mask.any():
                sub = {k: np.asarray(v)[mask] for k, v in q.items()}
                out[mask] = P.robustness(pred, sub)
        return out
    return fn


def _same_args(atoms: tuple[Atom, ...]) -> bool:
    first = atoms[0]
    names = [k for k, _ in first.args]
    for a in atoms:
        if a.kind != first.kind or [k for k, _ in a.args] != names:
            return False
        for (_, x), (_, y) in zip(a.args, first.args):
            if type(x) is not type(y):
                return False
            if isinstance(x, tuple) and len(x) != len(y):
                return False
    return True


def _region_rows(regions, rows):
    if isinstance(regions[0], Box):
        return Box, SimpleNamespace(lo=_per_row([r.lo for r in regions], rows),
                                    hi=_per_row([r.hi for r in regions], rows))
    return Ball, SimpleNamespace(center=_per_row([r.center for r in regions], rows),
                                 radius=np.asarray([r.radius for r in regions],
                                                   dtype=np.float64)[rows][:, None])


def _inside_rows(regions, rows, pos):
    kind, reg = _region_rows(regions, rows)
    return P._INSIDE[kind](pos, reg)


def _avoid_rows(regions, rows, pos):
    kind, reg = _region_rows(regions, rows)
    return P._AVOID[kind](pos, reg)


def _arg_list(atoms, name):
    return [a.arg(name) for a in atoms]


def _stacked_reach(atoms, q, rows):
    pos = P._get(q, "position", "reach")
    targets = _arg_list(atoms, "target")
    if isinstance(targets[0], (Box, Ball)):
        return _inside_rows(targets, rows, pos)
    eps = np.asarray(_arg_list(atoms, "eps"), dtype=np.float64)[rows][:, None]
    target = _per_row(targets, rows)
    return eps - P._norm([pos[..., d] - target[..., d] for d in range(pos.shape[-1])])


def _stacked_inside(atoms, q, rows):
    return _inside_rows(_arg_list(atoms, "region"), rows, P._get(q, "position", "inside"))


def _stacked_avoid(atoms, q, rows):
    return _avoid_rows(_arg_list(atoms, "region"), rows, P._get(q, "position", "avoid"))


def _scalar_rows(atoms, name, rows):
    return np.asarray(_arg_list(atoms, name), dtype=np.float64)[rows][:, None]


def _stacked_reach_angle(atoms, q, rows):
    angle = P._get(q, "angle", "reach_angle")
    return _scalar_rows(atoms, "eps", rows) - np.abs(P._wrap(angle - _scalar_rows(atoms, "target", rows)))


def _stacked_tip_above(atoms, q, rows):
    return P._get(q, "tip_height", "tip_above") - _scalar_rows(atoms, "height", rows)


def _stacked_hold_angle(atoms, q, rows):
    angle = P._get(q, "pole_angle", "hold_angle")
    steps = int(atoms[0].arg("steps"))
    r = _scalar_rows(atoms, "eps", rows) - np.abs(P._wrap(angle - _scalar_rows(atoms, "target", rows)))
    held = P._window_min(r, steps)
    if steps > 1:
        held[..., : steps - 1] = np.minimum(held[..., : steps - 1], 0.0)
    return held


def _obs_component(atoms, q, kind):
    obs = P._get(q, "obs", kind)
    dim = int(atoms[0].arg("dim"))
    if not 0 <= dim < obs.shape[-1]:
        raise P.PredicateError(f"{kind}: obs has {obs.shape[-1]} components, dim {dim} is out of range")
    return obs[..., dim]


def _stacked_above(atoms, q, rows):
    return _obs_component(atoms, q, "above") - _scalar_rows(atoms, "value", rows)


def _stacked_below(atoms, q, rows):
    return _scalar_rows(atoms, "value", rows) - _obs_component(atoms, q, "below")


#: kind -> (stacked formula, arguments that must be equal in every instance)
_STACKED = {
    "reach": (_stacked_reach, ()),
    "inside": (_stacked_inside, ()),
    "avoid": (_stacked_avoid, ()),
    "reach_angle": (_stacked_reach_angle, ()),
    "tip_above": (_stacked_tip_above, ()),
    "hold_angle": (_stacked_hold_angle, ("steps",)),
    "above": (_stacked_above, ("dim",)),
    "below": (_stacked_below, ("dim",)),
}


def _stack(preds: tuple[Pred, ...]):
    """The node ``(q, rows, cache) -> (B, T)`` of ``preds`` (see :class:`StackedPred`);
    connectives are split down to the atoms, so every atom can be cached."""
    first = preds[0]
    kind = type(first)
    same_kind = all(type(p) is kind for p in preds)
    if kind in (AndP, OrP) and same_kind:
        left = _stack(tuple(p.left for p in preds))
        right = _stack(tuple(p.right for p in preds))
        op = np.minimum if kind is AndP else np.maximum
        return lambda q, rows, cache: op(left(q, rows, cache), right(q, rows, cache))
    if all(p == first for p in preds):
        return _memo(("same", first),
                     lambda q, rows: np.broadcast_to(P.robustness(first, q), _shape_bt(q)))
    if not same_kind:
        return _memo(("rows", preds), _fallback(preds))
    if kind is Atom and _same_args(preds) and first.kind in _STACKED:
        formula, fixed = _STACKED[first.kind]
        if all(p.arg(name) == first.arg(name) for name in fixed for p in preds):
            return _memo(("stacked", preds),
                         lambda q, rows: np.broadcast_to(formula(preds, q, rows), _shape_bt(q)))
    return _memo(("rows", preds), _fallback(preds))


# --------------------------------------------------------------------------- start states and params


@dataclass
class StartPool:
    """Start states of ``n`` instances at one vertex: ``states[offset[k]:offset[k+1]]``
    are instance ``k``'s (``k`` a position, not an instance index)."""

    states: np.ndarray      # (M, state_dim)
    offsets: np.ndarray     # (n + 1,) int64

    @classmethod
    def from_list(cls, pools: Sequence[np.ndarray], state_dim: int) -> "StartPool":
        sizes = [len(p) for p in pools]
        if any(s == 0 for s in sizes):
            raise ValueError("every instance of a start pool needs at least one state")
        states = (np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, state_dim) for p in pools])
                  if pools else np.zeros((0, state_dim)))
        return cls(states, np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64))

    @property
    def n(self) -> int:
        return len(self.offsets) - 1

    def sizes(self) -> np.ndarray:
        return np.diff(self.offsets)

    def sample(self, row_instance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One start state per row, uniformly from its instance's pool (with replacement)."""
        row_instance = np.asarray(row_instance, dtype=np.int64)
        size = self.sizes()[row_instance]
        pick = self.offsets[row_instance] + np.floor(rng.random(row_instance.shape[0]) * size).astype(np.int64)
        return self.states[pick]

    def instance(self, k: int) -> np.ndarray:
        return self.states[self.offsets[k]:self.offsets[k + 1]]


#: Row layouts a :class:`RowParams` keeps the mapping of (``rows``).
_KEPT_ROW_LAYOUTS = 4


@dataclass(frozen=True)
class RowParams:
    """Environment parameters of ``n`` instances: the names that vary, as ``(n,)`` arrays."""

    names: tuple[str, ...]
    values: np.ndarray      # (n, len(names))
    # rows() by the row layout's bytes (a few layouts: an edge's ARS asks for the same one
    # at every iteration)
    _rows: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def from_instances(cls, params: Sequence[Mapping[str, float]]) -> "RowParams":
        if not params:
            return cls((), np.zeros((0, 0)))
        names = tuple(sorted(k for k in params[0] if len({float(p[k]) for p in params}) > 1))
        return cls(names, np.array([[float(p[k]) for k in names] for p in params],
                                   dtype=np.float64).reshape(len(params), len(names)))

    def rows(self, row_instance: np.ndarray) -> dict[str, np.ndarray]:
        """Per name, the ``(B,)`` values of the rows' instances (read-only). The same layout
        (equal ``row_instance``) gives the same mapping object, so what an environment keeps
        per mapping (``ObservedEnv``: the goals, boxes and detour graph of the rows) is
        made once per edge's ARS run, not once per iteration."""
        row_instance = np.asarray(row_instance, dtype=np.int64)
        key = (row_instance.shape, row_instance.tobytes())
        kept = self._rows.get(key)
        if kept is not None:
            return kept
        out = {}
        for k, name in enumerate(self.names):
            out[name] = values = self.values[row_instance, k]
            values.flags.writeable = False
        if len(self._rows) >= _KEPT_ROW_LAYOUTS:
            self._rows.pop(next(iter(self._rows)))
        self._rows[key] = out
        return out


# --------------------------------------------------------------------------- edge rollouts


@dataclass
class EdgeRollouts:
    """Per row: reward, success, the first state where the target was reached."""

    reward: np.ndarray        # (B,)
    success: np.ndarray       # (B,) bool
    reached: np.ndarray       # (B, state_dim): the state at t* (only meaningful where success)
    hit_time: np.ndarray      # (B,) int, -1 where not reached
    observations: np.ndarray  # (B, T + 1, obs_dim): for the normaliser


def edge_reward(target_r: np.ndarray, safe: np.ndarray, allow_start: bool,
                safety_penalty: float = 0.0, kept: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reward, success and hit time from target robustness and safety ``(B, T + 1)``.

    See the module docstring for the definition; ``safety_penalty`` is ``c``. ``kept``
    ``(B, T + 1)``: where given (an edge that must keep its final vertex's safety, as
    ``always b``), a rollout succeeds only if ``kept`` holds at every step from the
    target's first hit to the horizon, and each step from the first one where it fails is
    worth what an unsafe step is (``min(frozen, -1) - c``): reaching the target at once is
    then worth nothing unless the state is kept.
    """
    B, N = target_r.shape
    # Where every state is safe (a task without obstacles) the prefix test is skipped.
    unsafe = None if safe.all() else ~np.logical_and.accumulate(safe, axis=1)
    hit = target_r > 0
    if unsafe is not None:
        hit &= ~unsafe
    if not allow_start:
        hit[:, 0] = False
    success = hit.any(axis=1)
    first = np.where(success, hit.argmax(axis=1), -1)
    frozen = target_r[np.arange(B), np.maximum(first, 0)]
    # Per step: the frozen value from the hit on, else the robustness while safe so far,
    # else its penalised value; written over a copy (the same numbers as nested
    # np.where, without computing every branch at every step).
    values = np.array(target_r, order="C")
    if unsafe is not None:
        np.minimum(values, -1.0, out=values, where=unsafe)
        np.subtract(values, safety_penalty, out=values, where=unsafe)
    after = np.arange(N)[None, :] >= np.where(success, first, N)[:, None]
    np.copyto(values, frozen[:, None], where=after)
    if kept is not None:
        broken = after & ~np.logical_and.accumulate(kept | ~after, axis=1)
        lost = np.minimum(frozen, -1.0)[:, None] - safety_penalty
        np.copyto(values, np.broadcast_to(lost, values.shape), where=broken)
        success = success & ~broken[:, -1]
    reward = values[:, 1:].mean(axis=1) if N > 1 else values[:, 0]
    return reward, success, first


def _policy_actions(shape: PolicyShape, params: torch.Tensor, obs: np.ndarray,
                    mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """``params (C, P)``, ``obs (C, R, obs_dim)``, per-policy normalisation ``(C, obs_dim)``."""
    with torch.no_grad():
        return _act(shape.prepare(params), obs, mean[:, None, :], std[:, None, :])


def _act(policy: PreparedPolicy, obs: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """Actions of prepared policies on ``obs (C, R, obs_dim)``, normalised by ``mean``,
    ``std`` ``(C, 1, obs_dim)``, ``(obs_dim,)`` or ``obs``'s own shape (:func:`_spread`; in
    float64, then float32 for the network)."""
    x = np.subtract(obs, mean)
    x /= std
    return policy(torch.from_numpy(x.astype(np.float32))).numpy().astype(np.float64)


def _spread(values: np.ndarray, shape: tuple) -> np.ndarray:
    """A normalisation that broadcasts against observations of ``shape`` laid out at their
    full shape (contiguous): numpy then subtracts and divides in one loop over the rows
    instead of one loop of ``obs_dim`` (2-6) per row, 3-5x faster, the same numbers."""
    return np.ascontiguousarray(np.broadcast_to(values, shape))


def _per_policy(values, C: int, obs_dim: int) -> np.ndarray:
    """Normalisation ``(obs_dim,)`` (shared) or ``(C, obs_dim)``, shaped to broadcast against
    observations ``(C, R, obs_dim)``: a shared vector stays one (the same numbers, without
    a broadcast over ``C``)."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape == (obs_dim,):
        return values
    return np.broadcast_to(values, (C, obs_dim))[:, None, :]


def _quantities(env: BatchedEnv, states: np.ndarray, obs: np.ndarray, env_params) -> Quantities:
    """``env.quantities(states)``, from the observations ``obs`` of those states where the
    environment's class says how (``quantities_from_obs``; the arm's position is part of
    its observation). Looked up on the class, so a wrapper (``InputEnv``,
    ``ObservedEnv``) that forwards attributes to the environment it wraps keeps its own
    ``quantities``."""
    from_obs = getattr(type(env), "quantities_from_obs", None)
    if from_obs is None:
        return env.quantities(states, env_params)
    return from_obs(env, states, obs, env_params)


def _swap_leading(a: np.ndarray) -> np.ndarray:
    """``a (T, B, d)`` as a new C-contiguous ``(B, T, d)``: the same copy as
    ``a.transpose(1, 0, 2).copy()``, made as a 2-D transpose of ``d``-float records (one
    memory block per entry instead of ``d`` strided elements: 1.6-2.2x faster for a
    rollout's observations and states). ``a``'s last axis must be contiguous."""
    T, B, d = a.shape
    if d == 0 or a.strides[2] != a.itemsize or a.dtype.hasobject:
        return a.transpose(1, 0, 2).copy()
    records = a.view(np.dtype((np.void, d * a.itemsize)))[..., 0]   # (T, B)
    return records.T.copy().view(a.dtype).reshape(B, T, d)


def _no_kwargs(_obs) -> dict:
    return {}


def _observed_kwargs(env: BatchedEnv):
    """``obs -> step's keyword arguments``: ``observed=obs`` for an environment whose class
    steps from the observations it was given (``steps_observed``: the acrobot reuses their
    trigonometry), else none. Looked up on the class: a wrapper's ``observe`` may differ."""
    if getattr(type(env), "steps_observed", False):
        return lambda obs: {"observed": obs}
    return _no_kwargs


def rollout_edge(env: BatchedEnv, shape: PolicyShape, params: torch.Tensor, starts: np.ndarray,
                 row_instance: np.ndarray, target: StackedPred, safety: StackedPred,
                 row_params: RowParams, horizon: int, rng: np.random.Generator,
                 norm_mean: np.ndarray, norm_std: np.ndarray, allow_start: bool = False,
                 safety_penalty: float = 0.0, groups: int = 1,
                 hold: StackedPred | None = None) -> EdgeRollouts:
    """Roll out ``C`` policies ``params (C, P)`` from ``starts (C, R, state_dim)``.

    ``row_instance (C * R,)``: the instance position of every row (selects
    predicates and environment parameters); ``norm_mean``/``norm_std``
    ``(obs_dim,)`` or ``(C, obs_dim)``: the frozen observation normalisation.
    ``groups = m``: ``params`` holds ``C / m`` policies, each run from ``m`` consecutive
    start-state groups, as ``params.repeat_interleave(m, 0)`` (the same results; the
    normalisation is then shared, ``(obs_dim,)``). ``hold``: what must hold from the
    target's first hit to the horizon (:func:`edge_reward`'s ``kept``).
    """
    C, R, sd = starts.shape
    if params.shape[0] * groups != C:
        raise ValueError(f"{params.shape[0]} parameter vectors x {groups} groups for {C} "
                         f"start-state groups")
    B = C * R
    env_params = row_params.rows(row_instance) or None
    if groups > 1 and not (np.shape(norm_mean) == np.shape(norm_std) == (shape.obs_dim,)):
        raise ValueError("grouped rollouts share one normalisation (obs_dim,)")
    K = params.shape[0]
    mean, std = _per_policy(norm_mean, K, shape.obs_dim), _per_policy(norm_std, K, shape.obs_dim)
    # Time-major while it runs (each step reads and writes one contiguous block; a row-major
    # step slice is B rows far apart, 64 against 5 us per acrobot step of 1,220 rows), then
    # one row-major copy each for the predicates, the reward and the normaliser.
    steps = np.empty((horizon + 1, B, sd), dtype=np.float64)
    steps[0] = starts.reshape(B, sd)
    seen = np.empty((horizon + 1, B, shape.obs_dim), dtype=np.float64)
    # In the goal frame the observation hands its axes to the native actions (no second
    # computation of the vector, nothing kept between the two calls).
    frame = getattr(env, "observe_frame", None) if getattr(env, "transforms_actions", False) \
        else None
    # The dynamics' random numbers for the whole horizon in one draw (car2d: the rejection
    # sampler's rounds run over every step at once; docs/algorithm.md, "Random numbers").
    noise = env.step_noise(rng, B, horizon, env_params) \
        if rng is not None and hasattr(env, "step_noise") else None
    mean, std = (_spread(v, (K, groups * R, shape.obs_dim)) for v in (mean, std))
    observed = _observed_kwargs(env)
    with torch.no_grad():
        policy = shape.prepare(params, groups)  # the layer tensors, once for every step
        for t in range(horizon):  # the only loop: over time
            s = steps[t]
            step_rng = rng if noise is None else PreDrawnNoise(noise[t])
            if frame is None:
                obs = env.observe(s, env_params)
            else:
                obs, axes = frame(s, env_params)
            seen[t] = obs
            actions = _act(policy, obs.reshape(K, groups * R, -1), mean, std).reshape(B, -1)
            if frame is None:
                steps[t + 1] = env.step(s, actions, step_rng, env_params, **observed(obs))
            else:
                steps[t + 1] = env.step_native(
                    s, env.native_actions(s, actions, env_params, axes), step_rng, env_params)
    seen[horizon] = env.observe(steps[horizon], env_params)
    states = _swap_leading(steps)      # (B, horizon + 1, sd)
    del steps
    obs_all = _swap_leading(seen)
    del seen
    q = _quantities(env, states, obs_all, env_params)
    cache: dict = {}   # the safety's atoms are usually among the target's
    r = target.robustness(q, row_instance, cache)
    safe = safety.holds(q, row_instance, cache)
    kept = None if hold is None else hold.holds(q, row_instance, cache)
    reward, success, first = edge_reward(r, safe, allow_start, safety_penalty, kept)
    reached = states[np.arange(B), np.maximum(first, 0)]
    return EdgeRollouts(reward=reward, success=success, reached=reached, hit_time=first,
                        observations=obs_all)


# --------------------------------------------------------------------------- path rollouts


class PathRollouts:
    """What :func:`rollout_path` rolled out, kept time-major as it was computed (``steps
    (T + 1, B, state_dim)``, ``edges (T, B)``); :attr:`states` and :attr:`edge_index` are the
    row-major copies, :meth:`rows` the copy of a block of rows only (batched evaluation
    judges one instance at a time, so a chunk's states are never copied at once)."""

    def __init__(self, steps: np.ndarray, edges: np.ndarray):
        self.steps, self.edges = steps, edges

    def rows(self, lo: int, hi: int) -> np.ndarray:
        """States ``(hi - lo, T + 1, state_dim)`` of rows ``lo..hi-1``."""
        return _swap_leading(self.steps[:, lo:hi])

    @property
    def states(self) -> np.ndarray:
        """States ``(B, T + 1, state_dim)``."""
        return self.rows(0, self.steps.shape[1])

    @property
    def edge_index(self) -> np.ndarray:
        """``(B, T)``: the edge whose policy chose the action at step ``t``."""
        return self.edges.T.copy()


def rollout_path(env: BatchedEnv, shape: PolicyShape, params: torch.Tensor, targets: Sequence,
                 starts: np.ndarray, env_params: Mapping | None, horizon: int,
                 rng: np.random.Generator | None, norm_mean: np.ndarray, norm_std: np.ndarray,
                 edge_params: Sequence[Mapping] | None = None,
                 noise: np.ndarray | None = None, instances: int = 1) -> PathRollouts:
    """Rollouts of path policies: edge ``z`` runs until ``targets[z]`` holds.

    The rows are ``K = instances`` blocks of ``R = B / K`` rows, block ``k`` one
    instance's (``generator/batched.py`` rolls many instances out at once; one instance
    is ``K = 1``).  ``params (L, K, P)`` (or ``(L, P)`` for ``K = 1``): the policies of
    the path's ``L`` edges, per instance; ``norm_mean``/``norm_std`` ``(L, K, obs_dim)``
    (or ``(L, obs_dim)``); ``targets``: per edge, the region of the vertex it leads to,
    one predicate (every instance) or ``K`` (one per instance).  ``env_params``: what
    the dynamics get, ``edge_params`` (one mapping per edge): what edge ``z``'s policy
    observes with (an observation that depends on the edge, ``learn/observation.py``);
    both per row (a scalar, or a ``(B,)`` array).  ``noise``: the dynamics' random
    numbers drawn beforehand (``env.step_noise``, ``(horizon, B, ...)``), used in place
    of ``rng`` by ``step``.

    Switching follows the path monitor (``envs.monitor.monitor_path``): edge 0 is done
    at the first state (from ``s_0`` on) in its target, edge ``z + 1`` at the first
    *later* state in its own; after the last edge its policy keeps running (the final
    vertex's safety must still hold to the horizon), so the last target is not checked
    here.  All ``L`` policies are evaluated on every row (each instance's ``R`` rows in
    one product, of the shapes a one-instance rollout multiplies: a row's actions do
    not depend on which instances share its batch) and the row's current one is
    selected; the goal frame's native actions are computed for the rows whose edge acts.
    A loop over time only.
    """
    B, sd = starts.shape
    L = params.shape[0]
    K = int(instances)
    if B % K:
        raise ValueError(f"{B} rows are not {K} blocks of equal size")
    R = B // K
    params = params.reshape(L * K, -1)
    mean = np.asarray(norm_mean, dtype=np.float64).reshape(L * K, 1, -1)
    std = np.asarray(norm_std, dtype=np.float64).reshape(L * K, 1, -1)
    row_instance = np.repeat(np.arange(K), R)
    switch = [StackedPred(t if isinstance(t, Sequence) else [t]) for t in targets[:L - 1]]
    if any(len(p.preds) not in (1, K) for p in switch):
        raise ValueError(f"a target per instance needs {K} predicates")
    by_row = [row_instance if len(p.preds) == K else np.zeros(B, dtype=np.int64) for p in switch]
    observed = edge_params if edge_params is not None else [env_params] * L
    frame = getattr(env, "observe_frame", None) if edge_params is not None else None
    native = frame is not None and getattr(env, "transforms_actions", False)
    # time-major while rolling out: every step reads and writes contiguous rows
    steps = np.empty((horizon + 1, B, sd), dtype=np.float64)
    steps[0] = starts
    current = np.zeros(B, dtype=np.int64)
    edge_index = np.empty((horizon, B), dtype=np.int64)
    every_row = np.arange(B)
    mean, std = (_spread(v, (L * K, R, v.shape[-1])) for v in (mean, std))
    step_kwargs = _observed_kwargs(env)
    with torch.no_grad():
        policy = shape.prepare(params)  # the layer tensors, once for every step
        for t in range(horizon):
            s = steps[t]
            if L > 1:
                # At most one switch per state (k_{z+1} > k_z): the next edge's target is
                # checked from the following state on.
                q = env.quantities(s[:, None], env_params)
                hit = np.zeros(B, dtype=bool)
                for z in range(L - 1):  # over the path's edges (a handful), vectorised over rows
                    mask = current == z
                    if mask.any():
                        hit |= mask & (switch[z].robustness(q, by_row[z])[:, 0] > 0)
                current += hit
            acting = np.minimum(current, L - 1)
            edge_index[t] = acting
            if native:
                seen = [frame(s, observed[z]) for z in range(L)]
                x = np.stack([o for o, _ in seen])
            elif edge_params is None:
                obs = env.observe(s, env_params)
                x = np.broadcast_to(obs, (L, B, obs.shape[-1]))
            else:
                x = np.stack([env.observe(s, observed[z]) for z in range(L)])
            out = _act(policy, x.reshape(L * K, R, x.shape[-1]), mean, std).reshape(L, B, -1)
            step_rng = rng if noise is None else PreDrawnNoise(noise[t])
            if not native:
                actions = out[0] if L == 1 else out[acting, every_row]
                extra = step_kwargs(obs) if edge_params is None else {}
                steps[t + 1] = env.step(s, actions, step_rng, env_params, **extra)
                continue
            # Each edge's actions are relative to its own observation (the goal frame).
            if L == 1:
                actions = env.native_actions(s, out[0], observed[0], seen[0][1])
            else:
                actions = np.empty((B, env.action_dim), dtype=np.float64)
                for z in range(L):
                    rows = acting == z
                    if rows.any():
                        actions[rows] = env.native_actions(s[rows], out[z, rows], None,
                                                           _rows_of(seen[z][1], rows))
            steps[t + 1] = env.step_native(s, actions, step_rng, env_params)
    return PathRollouts(steps, edge_index)


def _rows_of(frame, rows: np.ndarray):
    """The goal frame's axes ``(u, v)`` at ``rows``."""
    return tuple(a[rows] for a in frame)
