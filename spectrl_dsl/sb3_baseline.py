"""The ``sb3`` baseline of ``spectrl bench``: reinforcement learning from scratch, per instance.

    jobs = sb3_jobs(["examples/reach_goal.spec"], instances=2)     # [Sb3Job]
    results = run_suite(jobs, job_fn=run_bench_job, workers=2)     # [Sb3Result] (suite.py)
    print(sb3_table(results, generator_results))                   # beside the generator's

The generator answers an unseen instance zero-shot; this baseline asks what it costs to
learn that instance alone. For each benchmark it takes the first ``instances`` unseen
instances the bench evaluates the generator on (:func:`unseen_instances`: the spec's
``test`` ranges in order, the training instances left out) and, per instance, algorithm
and seed, trains a fresh stable-baselines3 model on the instance's gymnasium environment
with the dense reward, ``InstanceEnv(ir, i, test_horizon, reward="robustness")`` (what
``generator.make_env(i, reward="robustness")`` returns; no generator is needed to build
it). The algorithms (:data:`ALGOS`): PPO, and SAC when the action space is continuous
(every built-in environment's is a ``Box``), at :data:`PPO_SETTINGS` (with
:data:`PPO_ENVS` environments) and :data:`SAC_SETTINGS` (stable-baselines3's defaults
otherwise, on the CPU, torch at ``threads`` intra-op threads).

After every :data:`CHECK_STEPS` environment steps of training the policy is evaluated
(deterministic actions) in the sparse environment of the same instance: a screen of
:data:`SCREEN_EPISODES` episodes, then, where the screen is above the threshold,
``eval_episodes`` episodes (seeded, so a job is a function of its :class:`Sb3Job`). The
instance is *reached* when that estimate is above the bench's success threshold (the
``threshold`` learn setting, 0.9 by default: the rule ``spectrl eval`` passes an instance
by), and the result records the environment steps trained to get there and their training
wall time (the evaluations left out); otherwise training stops at ``max_steps`` steps and
the result says "not reached".

The module imports stable-baselines3 only inside its functions: it is the optional extra
``spectrl_dsl[sb3]`` (:func:`require_sb3` says so where it is missing).
"""

from __future__ import annotations

import copy
import json
import os
import statistics
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from spectrl_dsl.catalog import MAX_INSTANCE_INDEX
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.learn.settings import effective_settings
from spectrl_dsl.learn.training import derive_seed
from spectrl_dsl.suite import Job, JobResult, SuiteError, run_job

__all__ = [
    "BASELINES",
    "ALGOS",
    "PPO_SETTINGS",
    "SAC_SETTINGS",
    "DEFAULT_INSTANCES",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_EVAL_EPISODES",
    "Sb3Unavailable",
    "Sb3Job",
    "Sb3Result",
    "require_sb3",
    "unseen_instances",
    "sb3_jobs",
    "bench_sb3_jobs",
    "run_sb3_job",
    "run_bench_job",
    "sb3_table",
    "write_sb3_report",
]

#: The baseline names ``spectrl bench --methods`` takes besides the training methods.
BASELINES = ("sb3",)
#: The algorithms, in the order they run and are reported.
ALGOS = ("ppo", "sac")
#: PPO: 4 environments of 256 steps per update (1024 steps); a learning rate of 1e-3
#: reached reach_goal's instance 1 in about half the steps of the default 3e-4 (measured).
PPO_ENVS = 4
PPO_SETTINGS: Mapping[str, object] = {"n_steps": 256, "learning_rate": 1e-3}
#: SAC: PPO's network size (64, 64) instead of the default (256, 256), a quarter of the cost
#: per step, and 1000 random steps first; reach_goal's instance 1 took about 16000 steps
#: (measured).
SAC_SETTINGS: Mapping[str, object] = {"learning_starts": 1000,
                                      "policy_kwargs": {"net_arch": [64, 64]}}
#: Environment steps of training between two evaluations (PPO: one update's rollouts).
CHECK_STEPS = {"ppo": PPO_ENVS * int(PPO_SETTINGS["n_steps"]), "sac": 1000}
#: Episodes of the screening evaluation after each :data:`CHECK_STEPS` steps.
SCREEN_EPISODES = 20
DEFAULT_INSTANCES = 2
DEFAULT_MAX_STEPS = 30_000
DEFAULT_EVAL_EPISODES = 100


class Sb3Unavailable(SuiteError):
    """stable-baselines3 is not installed."""


def require_sb3():
    """The ``stable_baselines3`` module, or :class:`Sb3Unavailable` naming the extra."""
    try:
        import stable_baselines3
    except ImportError:
        raise Sb3Unavailable("the sb3 baseline needs stable-baselines3: "
                             "pip install 'spectrl_dsl[sb3]'") from None
    return stable_baselines3


@dataclass(frozen=True)
class Sb3Job:
    """One benchmark x instance x algorithm x seed of the baseline."""

    spec: str
    instance: int
    algo: str = "ppo"
    seed: int = 0
    overrides: tuple[tuple[str, object], ...] = ()
    max_steps: int = DEFAULT_MAX_STEPS
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    threads: int = 1

    @property
    def benchmark(self) -> str:
        return Path(self.spec).stem

    @property
    def method(self) -> str:
        return f"sb3-{self.algo}"

    @property
    def label(self) -> str:
        return f"{self.benchmark}/{self.method}/instance {self.instance}/seed {self.seed}"

    def to_dict(self) -> dict:
        return {"spec": self.spec, "benchmark": self.benchmark, "instance": self.instance,
                "algo": self.algo, "seed": self.seed,
                "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in self.overrides},
                "max_steps": self.max_steps, "eval_episodes": self.eval_episodes,
                "threads": self.threads}


@dataclass(frozen=True)
class Sb3Result:
    """What one :class:`Sb3Job` measured. ``steps``: the environment steps trained (to the
    threshold where ``reached``, else all of them); ``train_seconds``: their training wall
    time, the evaluations left out; ``success``: the last estimate (None before any);
    ``not_applicable``: why the algorithm does not apply (SAC on discrete actions);
    ``error``: why the job failed."""

    job: Sb3Job
    reached: bool = False
    steps: int = 0
    train_seconds: float = 0.0
    success: float | None = None
    threshold: float | None = None
    evaluations: int = 0
    seconds: float = 0.0
    not_applicable: str | None = None
    error: str | None = None

    def describe(self) -> str:
        """One line for the bench's progress."""
        if self.error:
            return f"error: {self.error}"
        if self.not_applicable:
            return f"n/a: {self.not_applicable}"
        if self.reached:
            return (f"success {self.success:.2f} > {self.threshold} after {self.steps} steps "
                    f"({self.train_seconds:.0f} s of training)")
        last = "-" if self.success is None else f"{self.success:.2f}"
        return f"not reached in {self.steps} steps (last success {last})"

    def to_dict(self) -> dict:
        return {"job": self.job.to_dict(), "reached": self.reached, "steps": self.steps,
                "train_seconds": round(self.train_seconds, 3), "success": self.success,
                "threshold": self.threshold, "evaluations": self.evaluations,
                "seconds": round(self.seconds, 3), "not_applicable": self.not_applicable,
                "error": self.error}


# --------------------------------------------------------------------------- jobs


def unseen_instances(ir, count: int) -> list[int]:
    """The first ``count`` unseen instances the bench evaluates: the spec's ``test``
    ranges in their order (each in increasing index, an open one without end), an index
    once, the training instances left out."""
    train = set(ir.train.indices())
    seen: set[int] = set()
    out: list[int] = []
    for start, stop in ir.test.ranges:
        last = MAX_INSTANCE_INDEX if stop is None else min(stop, MAX_INSTANCE_INDEX)
        for i in range(start, last + 1):
            if len(out) >= count:
                return out
            if i not in train and i not in seen:
                seen.add(i)
                out.append(i)
    return out


def sb3_jobs(specs: Iterable[str | os.PathLike], instances: int = DEFAULT_INSTANCES,
             seeds: int | Sequence[int] = 1, overrides: Mapping[str, object] | None = None,
             algos: Sequence[str] = ALGOS, max_steps: int = DEFAULT_MAX_STEPS,
             eval_episodes: int = DEFAULT_EVAL_EPISODES, threads: int = 1) -> list[Sb3Job]:
    """Jobs for every spec x its first ``instances`` unseen instances x algorithm x seed
    (seeds ``0..N-1`` for an int), in that order. Compiles each spec (a spec error is a
    :class:`~spectrl_dsl.diagnostics.SpecError`)."""
    from spectrl_dsl.pipeline import compile_file

    algos = tuple(algos)
    unknown = [a for a in algos if a not in ALGOS]
    if unknown or not algos:
        raise SuiteError(f"unknown sb3 algorithm(s) {', '.join(unknown) or '(none given)'}; "
                         f"available: {', '.join(ALGOS)}")
    for name, value, low in (("instances", instances, 1), ("max_steps", max_steps, 1),
                             ("eval_episodes", eval_episodes, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise SuiteError(f"sb3 {name} must be an integer >= {low}, got {value!r}")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise SuiteError("no seeds given")
    ov = tuple(sorted((overrides or {}).items()))
    jobs = []
    for spec in (str(s) for s in specs):
        ir = compile_file(spec)
        for i in unseen_instances(ir, instances):
            jobs += [Sb3Job(spec, i, a, s, ov, max_steps, eval_episodes, threads)
                     for a in algos for s in seed_list]
    return jobs


# --------------------------------------------------------------------------- one job


def _success(model, env, episodes: int, seed: int) -> float:
    """The fraction of ``episodes`` episodes of ``env`` (the first reset seeded) that
    ``model`` (deterministic actions) satisfies."""
    successes = 0
    obs, _ = env.reset(seed=seed)
    for episode in range(episodes):
        if episode:
            obs, _ = env.reset()
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += bool(info["is_success"])
    return successes / episodes


def _model(sb3, algo: str, ir, index: int, horizon: int, seed: int):
    """A fresh model of ``algo`` on the dense environment of instance ``index``, or a
    string saying why ``algo`` does not apply."""
    import gymnasium as gym

    from spectrl_dsl.generator.instance_env import InstanceEnv

    def make():
        return InstanceEnv(ir, index, horizon, reward="robustness")

    if algo == "ppo":
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env(make, n_envs=PPO_ENVS, seed=seed)
        return sb3.PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                       **copy.deepcopy(dict(PPO_SETTINGS)))
    env = make()
    if not isinstance(env.action_space, gym.spaces.Box):
        env.close()
        return "SAC needs a continuous action space"
    return sb3.SAC("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                   **copy.deepcopy(dict(SAC_SETTINGS)))


def run_sb3_job(job: Sb3Job) -> Sb3Result:
    """Train ``job.algo`` on instance ``job.instance`` until its success is above the
    threshold or ``job.max_steps`` steps are spent (the module doc). Never raises for a
    failing job: the result carries the error. Top-level, so a ``spawn`` pool and Ray can
    ship it."""
    start = time.perf_counter()
    model = judge = None
    try:
        if job.algo not in ALGOS:
            raise SuiteError(f"unknown sb3 algorithm {job.algo!r}; available: {', '.join(ALGOS)}")
        sb3 = require_sb3()
        import torch

        from spectrl_dsl.generator.instance_env import InstanceEnv
        from spectrl_dsl.pipeline import compile_file

        if torch.get_num_threads() != int(job.threads):
            torch.set_num_threads(int(job.threads))
        ir = compile_file(job.spec)
        settings = effective_settings(ir, dict(job.overrides), seed=job.seed)
        horizon, threshold = int(settings["test_horizon"]), float(settings["threshold"])
        model = _model(sb3, job.algo, ir, job.instance, horizon,
                       derive_seed(job.seed, f"sb3:{job.algo}:{job.instance}") % 2**31)
        if isinstance(model, str):
            return Sb3Result(job, threshold=threshold, not_applicable=model,
                             seconds=time.perf_counter() - start)
        judge = InstanceEnv(ir, job.instance, horizon)   # sparse: is_success is the same
        trained, success, evaluations, reached = 0.0, None, 0, False
        while model.num_timesteps < job.max_steps:
            chunk = min(CHECK_STEPS[job.algo], job.max_steps - model.num_timesteps)
            t0 = time.perf_counter()
            model.learn(total_timesteps=chunk, reset_num_timesteps=False)
            trained += time.perf_counter() - t0
            evaluations += 1
            eval_seed = derive_seed(job.seed, f"sb3-eval:{job.instance}:{evaluations}")
            success = _success(model, judge, SCREEN_EPISODES, eval_seed)
            if success > threshold:
                success = _success(model, judge, job.eval_episodes, eval_seed + 1)
                if success > threshold:
                    reached = True
                    break
        return Sb3Result(job, reached=reached, steps=int(model.num_timesteps),
                         train_seconds=trained, success=success, threshold=threshold,
                         evaluations=evaluations, seconds=time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - a failing job is a result, not a crash of the suite
        return Sb3Result(job, error=f"{type(exc).__name__}: {exc}",
                         seconds=time.perf_counter() - start)
    finally:
        if model is not None and not isinstance(model, str):
            model.get_env().close()
        if judge is not None:
            judge.close()


def run_bench_job(job: Job | Sb3Job) -> JobResult | Sb3Result:
    """``spectrl bench``'s job function: a training method's :class:`~spectrl_dsl.suite.Job`
    (``suite.run_job``) or a baseline's :class:`Sb3Job` (:func:`run_sb3_job`), so both
    kinds share one pool."""
    return run_sb3_job(job) if isinstance(job, Sb3Job) else run_job(job)


# --------------------------------------------------------------------------- report


def _median(values):
    return statistics.median(values) if values else None


def _seconds(s: float | None) -> str:
    if s is None:
        return "-"
    return f"{s:.0f} s" if s < 60 else f"{s / 60:.1f} min"


def _generator_rows(bench: str, index: int, results: Sequence[JobResult]) -> list[list[str]]:
    rows = []
    methods: dict[str, list[JobResult]] = {}
    for r in results:
        if r.job.benchmark == bench:
            methods.setdefault(r.job.method, []).append(r)
    for method, rs in methods.items():
        good = [r for r in rs if r.error is None]
        found = [o for r in good for o in r.instances if o.index == index]
        if found:
            success = f"{_median([o.success for o in found]):.3f}"
            passed = f"{sum(o.passed for o in found)}/{len(found)} seeds"
            if len(found) < len(rs):
                passed += f" ({len(rs) - len(found)} did not try it)"
        else:
            success, passed = "-", "not tried" if good else "error"
        wall = (f"{_seconds(_median([r.train_seconds for r in good]))} training (whole task)"
                if good else "-")
        rows.append([bench, str(index), f"{method} (zero-shot)", success, passed,
                     "- (trained once on the train set)", wall])
    return rows


def _sb3_row(bench: str, index: int, method: str, rs: Sequence[Sb3Result]) -> list[str]:
    if all(r.not_applicable for r in rs):
        return [bench, str(index), method, "-", f"n/a ({rs[0].not_applicable})", "-", "-"]
    good = [r for r in rs if r.error is None and not r.not_applicable]
    hits = [r for r in good if r.reached]
    last = [r.success for r in good if r.success is not None]
    success = f"{_median(last):.3f}" if last else "-"
    passed = f"{len(hits)}/{len(rs)} seeds" + (f" ({len(rs) - len(good)} failed)"
                                                if len(good) < len(rs) else "")
    if hits:
        steps = str(int(_median([r.steps for r in hits])))
        wall = _seconds(_median([r.train_seconds for r in hits]))
    else:
        budget = max((r.job.max_steps for r in rs), default=0)
        steps, wall = f"not reached ({budget} steps)", "-"
    return [bench, str(index), method, success, passed, steps, wall]


def sb3_table(sb3_results: Sequence[Sb3Result], results: Sequence[JobResult] = ()) -> str:
    """The baseline beside the generators: per benchmark and unseen instance, each training
    method's zero-shot success (median over seeds), how many seeds passed it and the
    median training time (of the whole task, once), then each algorithm's success, how
    many seeds reached the threshold, and the median environment steps and training time
    it took them."""
    lines = ["| Benchmark | Instance | Method | Success (median) | Above threshold "
             "| Env steps to threshold (median) | Wall time (median) |",
             "|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, int], dict[str, list[Sb3Result]]] = {}
    for r in sb3_results:
        groups.setdefault((r.job.benchmark, r.job.instance), {}).setdefault(
            r.job.method, []).append(r)
    for (bench, index), by_method in groups.items():
        rows = _generator_rows(bench, index, results)
        rows += [_sb3_row(bench, index, m, rs) for m, rs in by_method.items()]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
    thresholds = sorted({r.threshold for r in sb3_results if r.threshold is not None})
    note = (f"\nThreshold: success > {', '.join(str(t) for t in thresholds)}; sb3 trains "
            f"from scratch per instance on make_env(i, reward=\"robustness\").\n"
            if thresholds else "")
    return "\n".join(lines) + "\n" + note


def write_sb3_report(sb3_results: Sequence[Sb3Result], results: Sequence[JobResult],
                     out_dir: str | os.PathLike) -> dict[str, Path]:
    """``sb3.json`` (every baseline job) and ``sb3.md`` (:func:`sb3_table`) in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"jobs": [r.to_dict() for r in sb3_results]}
    json_path = out / "sb3.json"
    json_path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    md_path = out / "sb3.md"
    md_path.write_text("# spectrl bench: sb3 baseline\n\n" + sb3_table(sb3_results, results))
    return {"sb3_json": json_path, "sb3_markdown": md_path}


def bench_sb3_jobs(jobs: Sequence[Job], instances: int = DEFAULT_INSTANCES,
                   algos: Sequence[str] = ALGOS, max_steps: int = DEFAULT_MAX_STEPS,
                   eval_episodes: int = DEFAULT_EVAL_EPISODES) -> list[Sb3Job]:
    """The baseline's jobs beside a bench's training jobs ``jobs``: per benchmark (with its
    overrides, in the order they first appear) and each of its seeds, :func:`sb3_jobs`. A
    spec that does not compile is a :class:`~spectrl_dsl.suite.SuiteError` naming it."""
    groups: dict[tuple[str, tuple], list[int]] = {}
    for job in jobs:
        seeds = groups.setdefault((job.spec, job.overrides), [])
        if job.seed not in seeds:
            seeds.append(job.seed)
    out: list[Sb3Job] = []
    for (spec, overrides), seeds in groups.items():
        try:
            out += sb3_jobs([spec], instances, seeds, dict(overrides), algos, max_steps,
                            eval_episodes)
        except SpecError as err:
            d = err.diagnostics[0] if err.diagnostics else None
            raise SuiteError(f"the sb3 baseline cannot list the unseen instances of {spec}: "
                             + (f"{d.code}: {d.message}" if d is not None else str(err))) from None
        except OSError as err:
            raise SuiteError(f"the sb3 baseline cannot read {spec}: {err.strerror or err}") from None
    return out
