"""One instance of a task as a ``gymnasium.Env``, and the controller's success in it.

    env = InstanceEnv(ir, 7, horizon=60)     # or generator.make_env(7)
    obs, info = env.reset(seed=0)            # from instance 7's initial distribution
    obs, reward, terminated, truncated, info = env.step(action)

The environment is the task's batched environment run with one row, with
instance ``i``'s parameters and initial distribution (``ir.instantiate``);
actions lie in ``[-1, 1]^action_dim``, observations are the environment's own
(what the edge policies' inputs are built from).

The spec decides the episode, read as the evaluation reads it: a trajectory
satisfies instance ``i``'s spec iff it satisfies some path of its abstract
graph in the sense of the path monitor (``envs/monitor.py:monitor_path``):
each edge's target reached in turn (at most one switch per state), the edge's
safety held until then, and the final vertex's safety held from there to the
horizon. Every path is tracked online, state by state. Then

* ``terminated`` (spec *violated*): no path can still succeed;
* ``terminated`` (spec *satisfied*): a path has reached its final vertex and
  that vertex has no safety left to hold (with one, as in ``... ensuring
  avoid(wall)``, the episode must run to the horizon to be judged);
* ``truncated``: the horizon (the ``test_horizon`` learn setting, the same
  number of steps as a ``spectrl eval`` rollout) is reached.

``stop_at_final=True`` ends a satisfied episode as soon as a path reaches its
final vertex, whatever safety that vertex still asks for (the finite-trace
reading of the paper: the trajectory ends there). It is not the evaluation's
verdict: a run that then leaves the final vertex's safe set counts as a
success here and as a failure in ``spectrl eval``.

Reward, by ``reward=`` (:data:`REWARDS`; an unknown name is a ``ValueError``):

* ``"sparse"`` (default): 1.0 on the step that ends a satisfied episode, else
  0.0, so the return of an episode is its success and the mean return a
  success estimate;
* ``"robustness"``: dense, from SPECTRL's quantitative semantics (the
  robustness of ``envs/predicates.py``, which the edge rewards of training
  read too). The *stage* after a step is the most edges completed on a path
  still alive (-1 when none is), and ``rho`` the largest target robustness of
  the current edge of the alive paths at that stage (None where those paths
  have completed every edge). The step's reward is the sum of

  - ``clip(rho_t - rho_{t-1}, -1, 1)`` when the stage is unchanged and both
    are defined (potential-based shaping: moving toward the target pays,
    moving away costs);
  - ``+EDGE_BONUS`` (1.0) per edge completed when the stage rises;
  - ``-SAFETY_PENALTY`` (1.0) when the stage falls or no path is left: the
    safety robustness of the edge (or of the final vertex's safety) being
    followed dropped to <= 0, which the path monitor reads as a violation;
  - the sparse reward: +1.0 on the step that ends a satisfied episode.

  Unclipped, the shaping steps of one stage sum to the robustness gained in
  it, so an episode's return grows with every edge completed and with the
  distance closed toward the current target.

Whatever the reward, ``info`` carries ``is_success`` (on the last step: the verdict; before it
False), ``progress`` (the most edges completed on a path still alive),
``final_reached_at`` (the step at which a path first reached its final
vertex, None before), ``target_robustness`` (``rho`` above, None where
undefined), ``state`` (the simulator state) and ``t`` (steps taken).

:func:`evaluate` runs a controller (``generator.controller(i)``) in this
environment, episode after episode, the way a reinforcement-learning user
would; it estimates the same success probability as ``spectrl eval``
(``PolicyGenerator.evaluate``), which rolls out the same path policy in one
batch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from spectrl_dsl.envs import make_env
from spectrl_dsl.envs import predicates
from spectrl_dsl.generator.evaluation import check_instance_index
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.values import Pred, TrueP

__all__ = ["InstanceEnv", "SpecTracker", "instance_paths", "EpisodeEvaluation", "evaluate",
           "REWARDS", "check_reward"]

#: The most paths of an abstract graph an :class:`InstanceEnv` tracks.
MAX_PATHS = 4096

#: The rewards an :class:`InstanceEnv` gives (see the module doc).
REWARDS = ("sparse", "robustness")
#: ``"robustness"``: the reward of each edge completed, and of breaking the safety followed.
EDGE_BONUS = 1.0
SAFETY_PENALTY = 1.0
#: ``"robustness"``: the largest change of target robustness one step is paid for.
DELTA_CLIP = 1.0


def check_reward(reward) -> str:
    """``reward`` if it names one of :data:`REWARDS`, else ``ValueError``."""
    if not isinstance(reward, str) or reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; choose one of: {', '.join(REWARDS)}")
    return reward


def instance_paths(inst, limit: int = MAX_PATHS) -> list[tuple[str, ...]]:
    """Every path of instance ``inst``'s abstract graph from its initial vertex to a final
    one (vertex ids), in a deterministic order (depth first, out-edges as the IR lists them)."""
    finals = set(inst.finals)
    out: list[tuple[str, ...]] = []
    stack: list[tuple[str, ...]] = [(inst.initial,)]
    while stack:
        path = stack.pop()
        u = path[-1]
        if u in finals and len(path) > 1:
            out.append(path)
            if len(out) > limit:
                raise ValueError(f"the abstract graph has more than {limit} paths to track")
        for e in reversed(inst.out_edges(u)):
            if e.dest not in path:
                stack.append(path + (e.dest,))
    return out


def _constraints(safety) -> tuple[Pred, ...]:
    if safety is None:
        return (TrueP(),)
    return tuple(safety) if isinstance(safety, tuple) else (safety,)


class _PathState:
    """The path monitor of one path, advanced one state at a time."""

    __slots__ = ("targets", "safeties", "final", "z", "start", "level", "alive")

    def __init__(self, targets, safeties, final):
        self.targets = targets      # per edge: a Pred
        self.safeties = safeties    # per edge: a tuple of Preds (c_1* ... c_m*)
        self.final = final          # a tuple of Preds
        self.reset()

    def reset(self) -> None:
        self.z, self.start, self.level, self.alive = 0, 0, 0, True

    @property
    def done(self) -> bool:
        return self.alive and self.z == len(self.targets)

    @property
    def final_trivial(self) -> bool:
        return all(isinstance(c, TrueP) for c in self.final)

    def _safe(self, constraints, holds) -> bool:
        # Greedy, as monitor_path: stay on the lowest constraint that still holds.
        for k in range(self.level, len(constraints)):
            if holds[constraints[k]]:
                self.level = k
                return True
        return False

    def advance(self, t: int, holds: Mapping[Pred, bool]) -> None:
        if not self.alive:
            return
        L = len(self.targets)
        if self.z == L:
            self.alive = self._safe(self.final, holds)
            return
        if not self._safe(self.safeties[self.z], holds):
            self.alive = False
            return
        low = self.start if self.z == 0 else self.start + 1
        if t >= low and holds[self.targets[self.z]]:
            self.z += 1
            self.start, self.level = t, 0
            # The next segment starts at this state: its constraint must hold here too.
            nxt = self.final if self.z == L else self.safeties[self.z]
            self.alive = self._safe(nxt, holds)


class SpecTracker:
    """Every path of an instance's abstract graph, judged online (see the module doc).

    ``step(quantities)`` takes the quantities of the latest states (a window of
    ``window`` states, time on axis 1, batch of one), returns nothing;
    ``satisfied``/``violated``/``decided`` read the verdict so far.
    """

    def __init__(self, inst, limit: int = MAX_PATHS):
        self.paths = instance_paths(inst, limit)
        if not self.paths:
            raise ValueError(f"instance {inst.index}: its abstract graph has no path to a final vertex")
        self._states = []
        preds: dict[Pred, None] = {}
        for path in self.paths:
            edges = [inst.edge(a, b) for a, b in zip(path[:-1], path[1:])]
            targets = tuple(e.target for e in edges)
            safeties = tuple(_constraints(e.safety) for e in edges)
            final = _constraints(inst.vertex(path[-1]).final_safety)
            self._states.append(_PathState(targets, safeties, final))
            for p in (*targets, *(c for s in safeties for c in s), *final):
                preds.setdefault(p, None)
        self.preds = tuple(preds)
        self.window = max(predicates.history_needed(p) for p in self.preds)
        self.t = -1
        self.final_reached_at: int | None = None
        self.robustness: dict[Pred, float] = {}

    def reset(self) -> None:
        self.t = -1
        self.final_reached_at = None
        self.robustness = {}
        for s in self._states:
            s.reset()

    def step(self, quantities) -> None:
        # holds = robustness > 0 (envs/predicates.py); the values are kept for the reward
        self.advance({p: float(predicates.robustness(p, quantities)[0, -1])
                      for p in self.preds})

    def advance(self, robustness: Mapping[Pred, float]) -> None:
        """One state on: ``robustness`` of every predicate of :attr:`preds` there (what
        :meth:`step` computes from the window of states)."""
        self.t += 1
        self.robustness = dict(robustness)
        verdict = {p: r > 0 for p, r in self.robustness.items()}
        for s in self._states:
            s.advance(self.t, verdict)
        if self.final_reached_at is None and self.satisfied:
            self.final_reached_at = self.t

    @property
    def satisfied(self) -> bool:
        """A path has reached its final vertex with every constraint held so far."""
        return any(s.done for s in self._states)

    @property
    def violated(self) -> bool:
        """No path can succeed any more."""
        return not any(s.alive for s in self._states)

    @property
    def decided(self) -> bool:
        """The verdict cannot change: violated, or satisfied with nothing left to hold."""
        return self.violated or any(s.done and s.final_trivial for s in self._states)

    @property
    def progress(self) -> int:
        return max((s.z for s in self._states if s.alive), default=0)

    @property
    def stage(self) -> int:
        """The most edges completed on a path still alive; -1 when none is."""
        return max((s.z for s in self._states if s.alive), default=-1)

    @property
    def target_robustness(self) -> float | None:
        """The largest robustness, at the latest state, of the current edge's target over
        the alive paths at :attr:`stage` that have an edge left; None where there is none."""
        stage = self.stage
        values = [self.robustness[s.targets[s.z]] for s in self._states
                  if s.alive and s.z == stage and s.z < len(s.targets)]
        return max(values, default=None)


class InstanceEnv(gym.Env):
    """Instance ``index`` of a task as a gymnasium environment (see the module doc).

    ``ir``: the task's IR (``compile_file``, or ``generator.ir``); ``horizon``:
    the steps of an episode (``generator.make_env`` passes the ``test_horizon``
    learn setting); ``stop_at_final`` and ``reward`` (one of :data:`REWARDS`): see the
    module doc. Spaces: actions ``Box(-1, 1, (action_dim,), float32)``,
    observations ``Box(-inf, inf, (obs_dim,), float64)``.
    """

    metadata = {"render_modes": []}

    def __init__(self, ir, index: int, horizon: int, stop_at_final: bool = False,
                 render_mode: str | None = None, reward: str = "sparse"):
        self.reward = check_reward(reward)
        self.ir = ir
        self.index = check_instance_index(index)
        self.instance = instantiate(ir, self.index)
        self.horizon = int(horizon)
        self.stop_at_final = bool(stop_at_final)
        if self.horizon < 1:
            raise ValueError(f"the horizon is a number of steps >= 1, got {horizon!r}")
        self.params = self.instance.params
        self.batched = make_env(ir.env.name, self.params, ir.env.gym_id)
        self.tracker = SpecTracker(self.instance)
        self.render_mode = render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.batched.action_dim,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.batched.obs_dim,),
                                                np.float64)
        self._window: list[np.ndarray] = []
        self._state: np.ndarray | None = None
        self._t = 0
        self._over = False
        self._stage, self._rho = 0, None

    def __repr__(self) -> str:
        return (f"InstanceEnv({self.ir.name!r}, instance={self.index}, env={self.ir.env.name}"
                f"{'(' + self.ir.env.gym_id + ')' if self.ir.env.gym_id else ''}, "
                f"horizon={self.horizon}, paths={len(self.tracker.paths)}"
                f"{', stop_at_final=True' if self.stop_at_final else ''}"
                f"{'' if self.reward == 'sparse' else ', reward=' + repr(self.reward)})")

    __str__ = __repr__

    @property
    def state(self) -> np.ndarray | None:
        """The simulator state ``(state_dim,)`` (a copy), or None before ``reset``."""
        return None if self._state is None else self._state[0].copy()

    def _observe(self) -> np.ndarray:
        return np.asarray(self.batched.observe(self._state, self.params)[0], dtype=np.float64)

    def _judge(self) -> None:
        self._window.append(self._state)
        if len(self._window) > self.tracker.window:
            self._window.pop(0)
        states = np.stack(self._window, axis=1)          # (1, w, state_dim)
        self.tracker.step(self.batched.quantities(states, self.params))

    def _info(self, final: bool) -> dict:
        return {"is_success": bool(final and self.tracker.satisfied),
                "progress": self.tracker.progress,
                "final_reached_at": self.tracker.final_reached_at,
                "target_robustness": self.tracker.target_robustness, "state": self.state,
                "t": self._t}

    def _shaped(self, rho: float | None) -> float:
        """The ``"robustness"`` reward of the latest step, less the success (module doc);
        ``rho``: the tracker's ``target_robustness`` now."""
        stage = self.tracker.stage
        if stage < 0 or stage < self._stage:
            r = -SAFETY_PENALTY
        elif stage > self._stage:
            r = EDGE_BONUS * (stage - self._stage)
        elif rho is not None and self._rho is not None:
            r = min(max(rho - self._rho, -DELTA_CLIP), DELTA_CLIP)
        else:
            r = 0.0
        self._stage, self._rho = stage, rho
        return r

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state = np.asarray(self.batched.reset(self.np_random, self.instance.init, n=1,
                                                    params=self.params), dtype=np.float64)
        self._window = []
        self.tracker.reset()
        self._t = 0
        self._over = False
        self._judge()
        self._stage, self._rho = self.tracker.stage, self.tracker.target_robustness
        return self._observe(), self._info(False)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._over:
            raise RuntimeError("the episode is over; call reset()")
        a = np.asarray(action, dtype=np.float64).reshape(1, self.batched.action_dim)
        self._state = np.asarray(self.batched.step(self._state, a, self.np_random, self.params),
                                 dtype=np.float64)
        self._t += 1
        self._judge()
        terminated = self.tracker.decided or (self.stop_at_final and self.tracker.satisfied)
        truncated = not terminated and self._t >= self.horizon
        self._over = terminated or truncated
        info = self._info(self._over)
        reward = 1.0 if info["is_success"] else 0.0
        if self.reward == "robustness":
            reward += self._shaped(info["target_robustness"])
        return self._observe(), reward, terminated, truncated, info

    def close(self) -> None:
        close = getattr(self.batched, "close", None)
        if close is not None:
            close()


@dataclass(frozen=True)
class EpisodeEvaluation:
    """The outcome of :func:`evaluate`: ``successes`` of ``episodes`` episodes of
    instance ``index`` (``success`` = their fraction, ``stderr`` its standard error)."""

    index: int
    path: tuple[str, ...]
    episodes: int
    successes: int
    mean_return: float
    mean_length: float

    @property
    def success(self) -> float:
        return self.successes / self.episodes

    @property
    def stderr(self) -> float:
        p = self.success
        return math.sqrt(p * (1 - p) / self.episodes)

    def __repr__(self) -> str:
        return (f"EpisodeEvaluation(instance={self.index}, path={'->'.join(self.path)}, "
                f"success={self.success:.3f} +- {self.stderr:.3f} over {self.episodes} episodes)")

    def to_dict(self) -> dict:
        return {"instance": self.index, "path": list(self.path), "episodes": self.episodes,
                "successes": self.successes, "success": self.success, "stderr": self.stderr,
                "mean_return": self.mean_return, "mean_length": self.mean_length}


def evaluate(generator, index: int, n_episodes: int = 100, seed: int = 0,
             horizon: int | None = None, batched: bool = True) -> EpisodeEvaluation:
    """The episodes of ``generator.make_env(index)`` driven by ``generator.controller(index)``:
    their successes (``info["is_success"]`` on each episode's last step), mean return
    (the sparse reward) and mean length.

    ``batched`` (default): the ``n_episodes`` episodes are rolled out at once by the
    instance's path policy (the controller's policies and edge switching on the batched
    environment, ``PolicyGenerator.policy(index).rollout``, seeded by ``seed``) and each
    trajectory is judged by this module's :class:`SpecTracker` state by state, as the
    environment judges an episode: its length is the step at which the verdict was decided,
    else the horizon. ``batched=False``: one gymnasium episode at a time through the
    controller (the first reset seeded with ``seed``); the same distribution of outcomes
    from other random numbers."""
    n = int(n_episodes)
    if n < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes!r}")
    if batched:
        return _evaluate_batched(generator, index, n, seed, horizon)
    env = generator.make_env(index, horizon=horizon)
    controller = generator.controller(index)
    successes, total_return, total_length = 0, 0.0, 0
    try:
        for episode in range(n):
            obs, _ = env.reset(seed=int(seed) if episode == 0 else None)
            controller.reset(obs)
            while True:
                obs, reward, terminated, truncated, info = env.step(controller.act(obs))
                total_return += reward
                if terminated or truncated:
                    break
            successes += bool(info["is_success"])
            total_length += info["t"]
    finally:
        env.close()
    return EpisodeEvaluation(int(index), controller.path, n, successes, total_return / n,
                             total_length / n)


def _evaluate_batched(generator, index: int, n: int, seed: int,
                      horizon: int | None) -> EpisodeEvaluation:
    index = check_instance_index(index)
    horizon = int(horizon or generator.settings["test_horizon"])
    if horizon < 1:
        raise ValueError(f"the horizon is a number of steps >= 1, got {horizon!r}")
    policy = generator.policy(index)
    states = policy.rollout(n, seed=int(seed), horizon=horizon)     # (n, horizon + 1, sd)
    inst = policy.instance
    tracker = SpecTracker(inst)
    q = generator.env.quantities(states, inst.params)
    robustness = {p: np.asarray(predicates.robustness(p, q), dtype=np.float64)
                  for p in tracker.preds}                          # each (n, horizon + 1)
    successes, total_length = 0, 0
    for row in range(n):
        tracker.reset()
        length = horizon
        for t in range(horizon + 1):   # state t is judged after step t (t = 0: reset)
            tracker.advance({p: float(r[row, t]) for p, r in robustness.items()})
            if t >= 1 and tracker.decided:     # the environment ends the episode there
                length = t
                break
        successes += bool(tracker.satisfied)
        total_length += length
    return EpisodeEvaluation(index, policy.path, n, successes, successes / n, total_length / n)
