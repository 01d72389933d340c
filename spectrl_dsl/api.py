"""The Python API of the backend: train a policy generator, run an instance, evaluate it.

    import spectrl_dsl
    gen = spectrl_dsl.train("examples/choice.spec")          # a PolicyGenerator
    env = gen.make_env(7)                                    # gymnasium.Env of instance 7
    ctrl = gen.controller(7)                                 # its whole path policy
    result = spectrl_dsl.evaluate(gen, 7, n_episodes=100)    # success in that env

docs/api.md is the guide. ``spectrl train`` and ``spectrl run`` are this
module's :func:`train_artifact` with progress bars and notes around it.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path

from spectrl_dsl.learn import methods
from spectrl_dsl.learn.methods import DEFAULT_METHOD, METHODS
from spectrl_dsl.learn.settings import effective_settings
from spectrl_dsl.learn.training_log import TrainingLog, tee

__all__ = ["DEFAULT_METHOD", "METHODS", "TrainOutcome", "EnvironmentProblem", "load_spec",
           "default_artifact", "train_settings", "matching_artifact", "train_artifact", "train",
           "evaluate"]

# DEFAULT_METHOD: the default method of ``train`` and ``spectrl run``/``train``, the one
# that generalised best over the whole suite (docs/results.md); METHODS: every method, the
# default first (``genrl-ir``, ``genrl``, the paper's GenRL, then the paper's baselines).
# Both are the registry's (``learn.methods``).


class EnvironmentProblem(Exception):
    """The task's environment cannot be trained (e.g. its states overflow): found by a
    quick probe before any training (``generator.validate.environment_problem``)."""


@dataclass
class TrainOutcome:
    """What :func:`train_artifact` did: ``artifact`` (the file), ``training`` (the
    ``learn.genrl.Training``, or None when a matching artifact was reused),
    ``trained``, ``seconds``, ``method`` and ``settings`` (the effective learn settings)."""

    artifact: Path
    training: object | None
    trained: bool
    seconds: float
    method: str
    settings: dict = field(default_factory=dict)


def _is_path(spec) -> bool:
    if isinstance(spec, os.PathLike):
        return True
    if not isinstance(spec, str):
        raise TypeError(f"a spec is a path or the text of a .spec file, got {type(spec).__name__}")
    return "\n" not in spec and (spec.endswith(".spec") or Path(spec).is_file())


def load_spec(spec, filename: str | None = None):
    """The IR of ``spec``: a path to a .spec file (``str`` ending in ``.spec`` or naming a
    file, or a ``Path``), or the text of one (``filename`` names it in diagnostics).
    Raises ``SpecError`` with every diagnostic."""
    from spectrl_dsl.pipeline import compile_file, compile_source

    if _is_path(spec):
        return compile_file(spec)
    return compile_source(spec, filename or "<input>")


def default_artifact(spec_file: os.PathLike | str, method: str | None = None) -> Path:
    """``build/STEM.genrl`` for the default method, ``build/STEM.METHOD.genrl`` for another."""
    method = method or DEFAULT_METHOD
    suffix = ".genrl" if method == DEFAULT_METHOD else f".{method}.genrl"
    return Path("build") / f"{Path(spec_file).stem}{suffix}"


def _check_method(method: str) -> None:
    methods.get(method)   # ValueError: unknown training method ...


def train_settings(ir, method: str = DEFAULT_METHOD, settings: Mapping[str, object] | None = None,
                   seed: int | None = None) -> dict:
    """The effective learn settings: the spec's ``learn { }``, then ``settings``, then
    ``seed`` (``learn.settings.SettingError`` for a bad one), then the settings ``method``
    fixes (the baselines' ``degree = 0``)."""
    fixed = methods.get(method).fixed_settings
    effective = effective_settings(ir, settings, seed)
    effective.update(fixed)
    return effective


def matching_artifact(path: os.PathLike | str, ir, settings: Mapping[str, object],
                      method: str = DEFAULT_METHOD) -> bool:
    """Whether ``path`` holds a policy generator of the same spec text, method, settings and
    seed (what ``spectrl run`` reuses). Reads the file as hostile (``read_artifact``)."""
    from spectrl_dsl.generator.artifact import read_artifact, sha256_text
    from spectrl_dsl.generator.generator import _settings_json

    path = Path(path)
    try:
        if not path.is_file():
            return False
    except OSError:  # e.g. a name too long: the output check says so
        return False
    manifest, _ = read_artifact(path)
    return (manifest.get("kind") != "checkpoint"
            and manifest.get("method", "genrl") == method
            and manifest["spec"].get("sha256") == sha256_text(ir.source or "")
            and manifest.get("hyperparameters") == _settings_json(settings))


def train_artifact(ir, path: os.PathLike | str, *, method: str = DEFAULT_METHOD,
                   settings: Mapping[str, object] | None = None, seed: int | None = None,
                   progress: Callable | None = None, resume: bool = False, reuse: bool = False,
                   log_dir: os.PathLike | str | None = None,
                   before_training: Callable[[], None] | None = None,
                   workers: int | None = None) -> TrainOutcome:
    """Train ``ir``'s policy generator with ``method`` and write its artifact to ``path``.

    ``settings``: learn-setting overrides (``{"iterations": 50}``); ``seed``: the
    run seed; ``progress``: a callback for ``learn.genrl.ProgressEvent``;
    ``resume``: continue from the checkpoint an interrupted run left next to
    ``path`` (methods that keep checkpoints: ``genrl-ir``, ``genrl``); ``reuse``: keep a matching artifact already at
    ``path`` (:func:`matching_artifact`) instead of training; ``log_dir``: write
    the training curves there (``learn.training_log.TrainingLog``);
    ``before_training``: called once it is decided that training runs (the CLI
    checks its output path there); ``workers``: processes that learn independent edges
    at once (``learn/parallel.py``; default ``$SPECTRL_TRAIN_WORKERS``, else 1; the
    artifact is the same for any number).

    Raises ``learn.settings.SettingError`` (a bad setting), :class:`EnvironmentProblem`,
    ``learn.genrl.TrainingError``, ``learn.genrl.TrainingInterrupted`` (Ctrl-C; its
    ``checkpoint`` attribute names the checkpoint, or None for a baseline) and
    ``generator.ArtifactError``.
    """
    from spectrl_dsl.generator.validate import environment_problem

    _check_method(method)
    path = Path(path)
    if resume and methods.resume_problem(method):
        raise ValueError(methods.resume_problem(method))
    effective = train_settings(ir, method, settings, seed)
    # ``resume`` after a training that finished (no checkpoint left, the artifact written):
    # that artifact is the result, as a reused one
    from spectrl_dsl.generator.generator import checkpoint_path, train_to_artifact  # torch

    finished = resume and not checkpoint_path(path).exists()
    if (reuse or finished) and matching_artifact(path, ir, effective, method):
        return TrainOutcome(path, None, False, 0.0, method, effective)
    if before_training is not None:
        before_training()
    # An environment whose states overflow must not cost the run.
    problem = environment_problem(ir, tuple(islice(iter(ir.train), 8)), int(effective["horizon"]))
    if problem:
        raise EnvironmentProblem(f"{ir.filename or '<input>'}: {problem}")
    log = None
    if log_dir is not None:
        log = TrainingLog(log_dir)
        progress = tee(progress, log)
    start = time.perf_counter()
    try:
        training, written = train_to_artifact(ir, path, effective, progress=progress,
                                              resume=resume, method=method, workers=workers)
    finally:
        if log is not None:
            log.close()
    return TrainOutcome(Path(written), training, True, time.perf_counter() - start, method,
                        effective)


def train(spec, *, output: os.PathLike | str | None = None, method: str = DEFAULT_METHOD,
          settings: Mapping[str, object] | None = None, seed: int | None = None,
          log_dir: os.PathLike | str | None = None, progress: Callable | None = None,
          reuse: bool = False, resume: bool = False, filename: str | None = None,
          workers: int | None = None):
    """Train the policy generator of ``spec`` and return it (a ``PolicyGenerator``).

    ``spec``: a path to a .spec file or its text (``filename`` then names it).
    ``output``: where to write the artifact (None: a temporary file, removed
    once loaded; give a path to keep it, to ``load_generator`` it later and to
    keep a checkpoint on Ctrl-C). ``method``: ``genrl-ir`` (default),
    ``genrl``, ``planner``, ``base1``, ``base2`` or ``base3`` (``METHODS``). ``settings``: learn-setting
    overrides, e.g. ``{"iterations": 50}``; ``seed``: the run seed (default:
    the spec's). ``log_dir``: write the training curves there (CSV, and
    TensorBoard event files when it is installed). ``progress``: a callback
    for every ``learn.genrl.ProgressEvent``. ``reuse``: return the generator
    already at ``output`` if it was trained from the same spec text, method,
    settings and seed; ``resume``: continue an interrupted run from its checkpoint.
    ``workers``: processes that train independent edges at once (default
    ``$SPECTRL_TRAIN_WORKERS``, else 1; the same generator for any number).
    """
    from spectrl_dsl.generator.generator import load_generator

    ir = load_spec(spec, filename)
    if output is not None:
        outcome = train_artifact(ir, output, method=method, settings=settings, seed=seed,
                                 progress=progress, resume=resume, reuse=reuse, log_dir=log_dir,
                                 workers=workers)
        return load_generator(outcome.artifact)
    if reuse or resume:
        raise ValueError("reuse and resume need the artifact's path: pass output=")
    with tempfile.TemporaryDirectory(prefix="spectrl-") as tmp:
        outcome = train_artifact(ir, Path(tmp) / "generator.genrl", method=method,
                                 settings=settings, seed=seed, progress=progress,
                                 log_dir=log_dir, workers=workers)
        generator = load_generator(outcome.artifact)
    generator.artifact_path = None
    return generator


def evaluate(generator, index: int, n_episodes: int = 100, seed: int = 0,
             horizon: int | None = None, batched: bool = True):
    """Instance ``index``'s success over ``n_episodes`` episodes of its gymnasium env
    (``generator.make_env``) driven by its controller (``generator.controller``):
    an ``EpisodeEvaluation`` (``success``, ``stderr``, ``mean_return``, ...), like
    stable-baselines3's ``evaluate_policy``. The episodes run as one batch (``batched``,
    the default; ``batched=False``: one gymnasium episode at a time);
    ``generator/instance_env.py``'s ``evaluate`` says how."""
    from spectrl_dsl.generator.instance_env import evaluate as run_episodes

    return run_episodes(generator, index, n_episodes, seed=seed, horizon=horizon,
                        batched=batched)
