"""Augmented Random Search, written for batches.

One ARS iteration (Mania et al. 2018, Algorithm 1 / V2; REFERENCE.md section 4):

1. draw ``N`` directions ``delta_k ~ N(0, I)`` (seeded ``torch.Generator``);
2. evaluate every candidate ``theta + nu delta_k`` and ``theta - nu delta_k`` **in one
   call** of the user's batched objective (the current ``theta`` rides along as
   the last row, so the curve and the "best parameters seen" are measured on
   ``theta`` itself, not on a lucky perturbation);
3. keep the ``b`` directions with the largest ``max(r+_k, r-_k)``;
4. ``sigma_R`` = standard deviation (population, as ``np.std``) of the ``2b``
   kept rewards;
5. ``theta += alpha / (b sigma_R) * sum_k (r+_k - r-_k) delta_k``.

There is no extra ``nu`` factor in step 5 and ``sigma_R`` is over the kept
rewards only: both are defects of the DiRL/GenRL copies of ARS that we do not
reproduce. The learning rate follows :class:`StepDecay` and really reaches
``final_step_size``. The best ``theta`` is returned as a *copy*.

The objective receives candidates ``(C, P)`` with ``C = 2N + 1`` (rows
``0..N-1`` are ``theta + nu delta``, ``N..2N-1`` are ``theta - nu delta``, row
``2N`` is ``theta``; with ``include_center=False``, ``C = 2N`` and the reward of
``theta`` is estimated by the mean of the ``2N`` rewards). It returns ``(C,)``
rewards, or ``(C, n)`` rewards (e.g. per training instance) that ``aggregate``
reduces to ``(C,)`` (e.g. :func:`spectrl_dsl.learn.kappa.softmin`).

Non-finite rewards (a diverging kappa unroll gives ``-inf``; NaN is read as
``-inf``) are replaced by the worst finite reward of the iteration before
ranking and updating, so one bad candidate never turns ``theta`` into NaN; an
iteration where every perturbed reward is non-finite makes no update.

Resuming (issue 34): inside :func:`recording` a :class:`Journal` keeps, for each
:func:`ars` run made, in order, an :class:`ARSState` after every iteration (the loop's
variables, the torch generator's state and the objective's own, e.g. its numpy
generator and observation normaliser, through ``objective_state``): references and
small copies, no I/O. A journal built from saved states replays the runs that were done
(their result, without one evaluation) and continues the one in progress from its last
iteration, so an interrupted edge resumed this way gives the same result as an
uninterrupted one.
"""

from __future__ import annotations

import contextlib
import hashlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace

import torch

from spectrl_dsl import catalog
from spectrl_dsl.learn.training import TrainingError

__all__ = ["ARSConfig", "StepDecay", "IterationRecord", "ARSResult", "ARSState", "Journal",
           "recording", "ars", "ars_step"]

Objective = Callable[[torch.Tensor], torch.Tensor]
Aggregator = Callable[[torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class StepDecay:
    """The learning-rate schedule: step decay from ``step_size`` to ``final_step_size``.

    The paper's rate is "conditionally step decayed, starting from 1 and
    decreasing to 0.1". Here the rate is multiplied by ``factor`` (clamped at
    ``final_step_size``) on either of two conditions, whichever comes first:

    * *plateau*: the reward of ``theta`` has not improved on the best so far by
      more than ``min_delta`` (relative to ``max(1, |best|)``) for ``patience``
      iterations; the plateau counter restarts after each drop;
    * *schedule*: a fixed fraction of the iteration budget has passed:
      the rate never exceeds the level reached by dropping once at each of
      ``fractions`` (by default at 1/2, 5/8, 3/4 and 7/8 of the iterations with
      factor 0.5: 1, 0.5, 0.25, 0.125, then 0.1 for the last eighth).

    So at least the last ``(1 - fractions[-1])`` share of any full run uses
    ``final_step_size``, and early stopping (see :class:`ARSConfig`) is only
    allowed once the rate has reached it.
    """

    step_size: float = 1.0
    final_step_size: float = 0.1
    factor: float = 0.5
    patience: int = 10
    min_delta: float = 1e-3
    fractions: tuple[float, ...] = (0.5, 0.625, 0.75, 0.875)

    def __post_init__(self) -> None:
        if not (self.step_size > 0 and self.final_step_size > 0):
            raise ValueError("step sizes must be positive")
        if self.final_step_size > self.step_size:
            raise ValueError(f"final_step_size {self.final_step_size} exceeds step_size {self.step_size}")
        if not 0 < self.factor < 1:
            raise ValueError(f"decay factor must lie in (0, 1), got {self.factor}")
        if self.patience < 1:
            raise ValueError("patience must be >= 1")
        if any(not 0 < f < 1 for f in self.fractions) or list(self.fractions) != sorted(self.fractions):
            raise ValueError("fractions must be increasing and inside (0, 1)")

    def scheduled(self, iteration: int, iterations: int) -> float:
        """The highest rate the fixed-fraction schedule allows at ``iteration`` (0-based)."""
        drops = sum(1 for f in self.fractions if iteration >= f * iterations)
        return max(self.final_step_size, self.step_size * self.factor ** drops)

    def drop(self, lr: float) -> float:
        return max(self.final_step_size, lr * self.factor)


@dataclass(frozen=True)
class ARSConfig:
    """ARS hyperparameters; the defaults are the paper's (``catalog.LEARN_SETTINGS``)."""

    directions: int = 30
    top_directions: int = 8
    exploration_noise: float = 0.05
    iterations: int = 200
    schedule: StepDecay = field(default_factory=StepDecay)
    include_center: bool = True
    #: stop when the rate is at its floor and the reward has not improved for
    #: ``schedule.patience`` iterations.
    early_stopping: bool = False
    #: stop as soon as the reward of ``theta`` reaches this value (e.g. an edge
    #: success criterion encoded in the reward); None: never.
    target: float | None = None

    def __post_init__(self) -> None:
        if self.directions < 1 or self.iterations < 1:
            raise ValueError("directions and iterations must be >= 1")
        if not 1 <= self.top_directions <= self.directions:
            raise ValueError(f"top_directions must lie in 1..directions ({self.directions}), "
                             f"got {self.top_directions}")
        if not self.exploration_noise > 0:
            raise ValueError("exploration_noise must be positive")

    @classmethod
    def from_settings(cls, settings: Mapping[str, object], iterations_key: str = "iterations",
                      **overrides) -> "ARSConfig":
        """From ``learn { }`` settings (keys of ``catalog.LEARN_SETTINGS``; missing keys
        take the catalogue's defaults). ``iterations`` bounds every phase: a phase with a
        setting of its own (``kappa_iterations``) runs at most ``iterations`` iterations
        too (issue 34: ``iterations = 20`` left kappa's runs at their 200)."""
        def get(key):
            return settings.get(key, catalog.LEARN_SETTINGS[key].default)

        schedule = StepDecay(step_size=float(get("step_size")),
                             final_step_size=float(get("final_step_size")))
        iterations = min(int(get(iterations_key)), int(get("iterations")))
        config = cls(directions=int(get("directions")), top_directions=int(get("top_directions")),
                     exploration_noise=float(get("exploration_noise")),
                     iterations=iterations, schedule=schedule)
        return replace(config, **overrides) if overrides else config


@dataclass(frozen=True)
class IterationRecord:
    iteration: int
    reward: float          # reward of theta before this iteration's update
    best_reward: float     # best reward of theta so far (including this one)
    lr: float              # learning rate used by this iteration's update
    max_candidate: float   # best perturbed reward of the iteration
    sigma_r: float         # std of the 2b kept rewards (0: no update)
    nonfinite: int         # perturbed candidates whose reward was not finite
    instance_rewards: tuple[float, ...] | None = None  # theta's per-instance rewards
    resumed: bool = False  # replayed from a checkpoint (run before the interrupt), not run now


@dataclass
class ARSResult:
    best_params: torch.Tensor     # a copy of the best theta seen
    best_reward: float
    best_iteration: int
    final_params: torch.Tensor    # theta after the last update (a copy)
    history: list[IterationRecord]
    iterations_run: int
    stopped_early: str | None     # None, "target" or "plateau"
    evaluations: int              # calls of the objective
    seconds: float


@dataclass(frozen=True)
class ARSState:
    """Everything :func:`ars` needs to go on after ``iteration`` iterations of a run (or,
    ``done``, to return its result without running): what a checkpoint keeps of an ARS
    run in progress. ``key`` fingerprints the run's start (``theta0``, the configuration),
    so a state is never applied to another run; ``generator``: the torch generator's
    state (``Generator.get_state``); ``objective``: the objective's own state
    (``objective_state``), or None."""

    key: str
    iteration: int
    theta: torch.Tensor
    lr: float
    best_params: torch.Tensor
    best_reward: float
    best_iteration: int
    since_improvement: int
    history: Sequence[IterationRecord]   # its first ``iteration`` records are this state's
    evaluations: int
    generator: torch.Tensor
    objective: object = None
    stopped: str | None = None
    done: bool = False


class Journal:
    """The :func:`ars` runs of one unit of work (an edge), in the order they are made:
    ``runs[k]`` is the latest :class:`ARSState` of the ``k``-th run. Built from saved
    states (a checkpoint), the runs replay them (see the module docstring)."""

    def __init__(self, runs: Sequence[ARSState] = (), label: str = ""):
        self.runs: list[ARSState] = list(runs)
        self.label = label
        self._next = 0

    def open(self, key: str) -> tuple[int, ARSState | None]:
        """The next run's slot, and its saved state (None: none)."""
        slot, self._next = self._next, self._next + 1
        saved = self.runs[slot] if slot < len(self.runs) else None
        if saved is not None and saved.key != key:
            self.refuse(slot)
        return slot, saved

    def refuse(self, slot: int):
        """A saved state that does not fit its run: ``TrainingError``."""
        where = f" of edge {self.label}" if self.label else ""
        raise TrainingError(f"the checkpoint's ARS run {slot + 1}{where} does not fit this "
                            f"training (made by another version?); train again without "
                            f"--resume")

    def record(self, slot: int, state: ARSState) -> None:
        """``state`` is now run ``slot``'s (one store: an interrupt never leaves half a state)."""
        if slot < len(self.runs):
            self.runs[slot] = state
        else:
            self.runs.append(state)


_JOURNALS: list[Journal | None] = []


@contextlib.contextmanager
def recording(journal: Journal | None) -> Iterator[Journal | None]:
    """The :func:`ars` runs made inside record themselves in ``journal`` (None: nowhere)."""
    _JOURNALS.append(journal)
    try:
        yield journal
    finally:
        _JOURNALS.pop()


def _run_key(theta0: torch.Tensor, config: "ARSConfig", candidates: int) -> str:
    digest = hashlib.sha256(repr((config, candidates, str(theta0.dtype),
                                  tuple(theta0.shape))).encode())
    digest.update(theta0.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:32]


def _aggregate(rewards: torch.Tensor, aggregate: Aggregator | None, expected: int) -> tuple[torch.Tensor, torch.Tensor | None]:
    rewards = torch.as_tensor(rewards)
    per_instance = None
    if rewards.dim() == 2:
        if aggregate is None:
            raise ValueError("the objective returned per-instance rewards (C, n); pass an aggregator")
        per_instance = rewards
        rewards = aggregate(rewards)
    if rewards.dim() != 1 or rewards.shape[0] != expected:
        raise ValueError(f"the objective must return ({expected},) rewards, got {tuple(rewards.shape)}")
    rewards = rewards.to(torch.float64)
    # NaN reads as -inf (torch.nan_to_num would also clamp +-inf to finite values).
    return torch.where(torch.isnan(rewards), float("-inf"), rewards), per_instance


def ars_step(theta: torch.Tensor, deltas: torch.Tensor, r_plus: torch.Tensor, r_minus: torch.Tensor,
             top: int, lr: float) -> tuple[torch.Tensor, float]:
    """The ARS update for fixed directions and rewards: ``(new theta, sigma_R)``.

    ``deltas (N, P)``; ``r_plus``/``r_minus`` ``(N,)`` rewards of ``theta +- nu delta``.
    Non-finite rewards are replaced by the worst finite one; with no finite
    reward, or ``sigma_R == 0`` (all kept rewards equal, so every
    ``r+ - r-`` is 0 as well), ``theta`` is returned unchanged (a copy).
    """
    rp = torch.as_tensor(r_plus, dtype=torch.float64)
    rm = torch.as_tensor(r_minus, dtype=torch.float64)
    both = torch.cat([rp, rm])
    finite = torch.isfinite(both)
    if not bool(finite.all()):   # (the usual case, every reward finite, needs no replacing)
        if not finite.any():
            return theta.clone(), 0.0
        worst = both[finite].min()
        rp = torch.where(torch.isfinite(rp), rp, worst)
        rm = torch.where(torch.isfinite(rm), rm, worst)
    # Exactly `top` directions; ties broken by the lower direction index (stable sort).
    order = torch.sort(torch.maximum(rp, rm), descending=True, stable=True).indices[:top]
    kept_p, kept_m = rp[order], rm[order]
    sigma = torch.cat([kept_p, kept_m]).std(unbiased=False).item()
    if not sigma > 1e-12:
        return theta.clone(), 0.0
    weights = (kept_p - kept_m) / (top * sigma)
    step = weights.to(deltas.dtype) @ deltas[order]
    return theta + lr * step, sigma


def ars(evaluate: Objective, theta0: torch.Tensor, config: ARSConfig = ARSConfig(), *,
        generator: torch.Generator | None = None, seed: int | None = None,
        aggregate: Aggregator | None = None,
        callback: Callable[[IterationRecord], None] | None = None,
        objective_state: tuple[Callable[[], object], Callable[[object], None]] | None = None
        ) -> ARSResult:
    """Maximise ``evaluate`` from ``theta0 (P,)`` by ARS; see the module docstring.

    Randomness comes only from ``generator`` (or a fresh one seeded with
    ``seed``, default 0), so a run is reproducible. ``callback`` is called with
    every :class:`IterationRecord` (progress bars, checkpoints; an exception
    raised there, e.g. KeyboardInterrupt, propagates after the record is kept).
    ``objective_state``: ``(get, set)`` of the objective's own state (what ``evaluate``
    changes besides its result: its numpy generator, a normaliser), for a
    :class:`Journal` (:func:`recording`); a run replayed from a saved state calls
    ``callback`` with its records first (``resumed=True``).
    """
    if generator is None:
        generator = torch.Generator().manual_seed(0 if seed is None else int(seed))
    theta = torch.as_tensor(theta0).detach().clone()
    if theta.dim() != 1:
        raise ValueError(f"theta0 must be a vector (P,), got {tuple(theta.shape)}")
    if not theta.is_floating_point():
        theta = theta.to(torch.float32)
    n, b, nu = config.directions, config.top_directions, config.exploration_noise
    schedule = config.schedule
    lr = schedule.step_size
    n_candidates = 2 * n + (1 if config.include_center else 0)

    best_params, best_reward, best_iteration = theta.clone(), float("-inf"), -1
    since_improvement = 0
    history: list[IterationRecord] = []
    stopped = None
    evaluations = 0
    start = time.perf_counter()
    first = 0

    journal = _JOURNALS[-1] if _JOURNALS else None
    slot = None
    if journal is not None:
        key = _run_key(theta, config, n_candidates)
        slot, saved = journal.open(key)
        if saved is not None:
            if saved.theta.shape != theta.shape or saved.best_params.shape != theta.shape \
                    or len(saved.history) < saved.iteration:
                journal.refuse(slot)
            theta, lr = saved.theta.to(theta.dtype).clone(), saved.lr
            best_params, best_reward = saved.best_params.to(theta.dtype).clone(), saved.best_reward
            best_iteration, since_improvement = saved.best_iteration, saved.since_improvement
            history = list(saved.history[:saved.iteration])
            evaluations, stopped = saved.evaluations, saved.stopped
            first = saved.iteration
            generator.set_state(saved.generator)
            if objective_state is not None and saved.objective is not None:
                objective_state[1](saved.objective)
            if callback is not None:
                for record in history:
                    callback(replace(record, resumed=True))
            if saved.done:
                return ARSResult(best_params=best_params.clone(), best_reward=best_reward,
                                 best_iteration=best_iteration, final_params=theta.clone(),
                                 history=history, iterations_run=len(history),
                                 stopped_early=stopped, evaluations=evaluations,
                                 seconds=time.perf_counter() - start)

    for iteration in range(first, config.iterations):
        deltas = torch.randn(n, theta.shape[0], generator=generator, dtype=theta.dtype)
        scaled = nu * deltas
        parts = [theta + scaled, theta - scaled]
        if config.include_center:
            parts.append(theta.unsqueeze(0))
        candidates = torch.cat(parts)
        with torch.no_grad():
            raw = evaluate(candidates)
        evaluations += 1
        rewards, per_instance = _aggregate(raw, aggregate, n_candidates)
        r_plus, r_minus = rewards[:n], rewards[n:2 * n]
        if config.include_center:
            reward = rewards[2 * n].item()
            inst = None if per_instance is None else tuple(float(x) for x in per_instance[2 * n])
        else:
            finite = rewards[:2 * n][torch.isfinite(rewards[:2 * n])]
            reward = finite.mean().item() if finite.numel() == 2 * n else float("-inf")
            inst = None

        scale = max(1.0, abs(best_reward)) if best_reward > float("-inf") else 1.0
        if reward > best_reward + schedule.min_delta * scale or best_iteration < 0:
            since_improvement = 0
        else:
            since_improvement += 1
        if reward > best_reward or best_iteration < 0:
            best_params, best_reward, best_iteration = theta.clone(), reward, iteration

        # Learning rate for this update: the fixed-fraction cap, and a plateau drop.
        lr = min(lr, schedule.scheduled(iteration, config.iterations))
        if since_improvement >= schedule.patience and lr > schedule.final_step_size:
            lr = schedule.drop(lr)
            since_improvement = 0

        record_lr = lr
        plateau_stop = (config.early_stopping and lr <= schedule.final_step_size
                        and since_improvement >= schedule.patience)
        target_hit = config.target is not None and reward >= config.target
        if not (plateau_stop or target_hit):
            theta, sigma = ars_step(theta, deltas, r_plus, r_minus, b, lr)
        else:
            sigma = 0.0
        max_candidate = rewards[:2 * n].max().item()
        record = IterationRecord(
            iteration=iteration, reward=reward, best_reward=best_reward, lr=record_lr,
            max_candidate=max_candidate, sigma_r=sigma,
            nonfinite=int((~torch.isfinite(rewards[:2 * n])).sum()), instance_rewards=inst)
        history.append(record)
        if target_hit:
            stopped = "target"
        elif plateau_stop:
            stopped = "plateau"
        if journal is not None:
            journal.record(slot, ARSState(
                key=key, iteration=iteration + 1, theta=theta, lr=lr, best_params=best_params,
                best_reward=best_reward, best_iteration=best_iteration,
                since_improvement=since_improvement, history=history,   # (appended to only)
                evaluations=evaluations, generator=generator.get_state(),
                objective=None if objective_state is None else objective_state[0](),
                stopped=stopped, done=stopped is not None or iteration + 1 == config.iterations))
        if callback is not None:
            callback(record)
        if stopped is not None:
            break

    return ARSResult(best_params=best_params.clone(), best_reward=best_reward,
                     best_iteration=best_iteration, final_params=theta.clone(), history=history,
                     iterations_run=len(history), stopped_early=stopped,
                     evaluations=evaluations, seconds=time.perf_counter() - start)
