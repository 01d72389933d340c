"""The benchmark suite behind ``spectrl bench``: jobs, backends, aggregation, reports.

    jobs    = default_suite(methods=("genrl",), seeds=5)     # or quick_suite(), suite_of(paths)
    results = run_suite(jobs, backend="local", workers=2)    # [JobResult], in job order
    table   = aggregate(results)                             # [Summary] per benchmark x method
    write_report(results, table, "build/bench", meta)        # results.json, results.md

A *job* is one benchmark (a .spec file) trained and evaluated with one method
and one seed. :func:`run_job` is a pure function of its :class:`Job` (the
spec, method, seed, settings overrides and thread count; every random choice
of training and evaluation is seeded from the job's seed), so a job gives the
same :class:`JobResult` wherever it runs; only the wall time differs, and
:meth:`JobResult.outcome` leaves it out. Results are collected in job order,
never in completion order.

Backends:

* ``local`` (default): ``workers`` spawned processes (``spectrl_dsl/pool.py``, the
  package's one process pool; ``workers == 1`` runs the jobs in this process);
* ``ray``: one Ray task per job, on the cluster at ``address`` or on a local Ray
  started here with ``num_cpus = workers`` and no dashboard (usage statistics
  off). Ray is the optional extra ``spectrl_dsl[ray]``.

Each job sets torch to ``job.threads`` intra-op threads (1 by default): the
jobs of a pool do not oversubscribe the cores, and a job's arithmetic does not
depend on the machine's core count.

Evaluation follows the paper (section 6, appendix "Testing Methodology"):
every training instance and the spec's ``test`` instances, an open range tried
in increasing index until ``max_failures`` consecutive failures; success iff
the probability from ``rollouts`` rollouts is above ``threshold``.
:func:`aggregate` takes the median over seeds (the paper reports the median
of five runs) and puts the paper's numbers (``paper_results``) beside it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from spectrl_dsl import protocols
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.learn import methods
from spectrl_dsl.paper_results import PAPER_RESULTS, PaperResult, paper_result
from spectrl_dsl.pool import Pool, WorkerDied

__all__ = [
    "SuiteError",
    "Job",
    "InstanceOutcome",
    "JobResult",
    "Summary",
    "METHODS",
    "BACKENDS",
    "QUICK_BENCHMARKS",
    "QUICK_OVERRIDES",
    "QUICK_MAX_UNSEEN",
    "examples_dir",
    "default_suite",
    "quick_suite",
    "suite_of",
    "run_job",
    "run_suite",
    "aggregate",
    "markdown_table",
    "write_report",
]

BACKENDS = ("local", "ray")

#: The quick suite (CI): small Car2D benchmarks with tiny iteration counts.
QUICK_BENCHMARKS = ("reach_init", "reach_both_obs")
QUICK_OVERRIDES: tuple[tuple[str, object], ...] = (
    ("iterations", 10), ("kappa_iterations", 10), ("rollouts", 100), ("edge_rollouts", 50))
#: The quick suite stops trying unseen instances after this many.
QUICK_MAX_UNSEEN = 20


class SuiteError(Exception):
    """A suite that cannot be built or run (unknown method, missing Ray, no benchmarks)."""


@dataclass(frozen=True)
class Job:
    """One benchmark x method x seed; everything the result depends on."""

    spec: str
    method: str = "genrl"
    seed: int = 0
    overrides: tuple[tuple[str, object], ...] = ()
    max_unseen: int | None = None   # stop trying unseen instances after this many
    threads: int = 1
    # ``spectrl_dsl.protocols``: "ours" (the spec as written) or "paper" (``train``: the
    # training rounds, the rest of the spec's instances unseen; ``budget``: the iterations)
    protocol: str = "ours"
    train: tuple[int, ...] | None = None
    budget: int | None = None

    @property
    def benchmark(self) -> str:
        return Path(self.spec).stem

    @property
    def label(self) -> str:
        budget = "" if self.budget is None else f"/{self.budget} it."
        return f"{self.benchmark}/{self.method}/seed {self.seed}{budget}"

    @property
    def tag(self) -> str:
        """What tells this job's artifact from the other budgets' ("" for protocol ours)."""
        return "" if self.protocol == "ours" else f"-{self.protocol}-it{self.budget}"

    def to_dict(self) -> dict:
        return {"spec": self.spec, "benchmark": self.benchmark, "method": self.method,
                "seed": self.seed, "overrides": {k: _jsonable(v) for k, v in self.overrides},
                "max_unseen": self.max_unseen, "threads": self.threads,
                "protocol": self.protocol,
                "train": None if self.train is None else list(self.train), "budget": self.budget}


@dataclass(frozen=True)
class InstanceOutcome:
    index: int
    train: bool
    success: float
    passed: bool
    path: tuple[str, ...] = ()
    error: str | None = None

    def to_dict(self) -> dict:
        return {"instance": self.index, "kind": "train" if self.train else "unseen",
                "success": self.success, "passed": self.passed, "path": list(self.path),
                "error": self.error}


@dataclass(frozen=True)
class JobResult:
    """What one job measured. ``error`` is set (and the counts are 0) when it failed."""

    job: Job
    train_total: int = 0
    train_success: int = 0
    unseen_success: int = 0
    unseen_tried: int = 0
    instances: tuple[InstanceOutcome, ...] = ()
    guards: tuple[tuple[str, str], ...] = ()
    dropped: tuple[tuple[str, tuple[int, ...]], ...] = ()
    artifact_sha256: str | None = None
    seconds: float = field(default=0.0, compare=False)
    train_seconds: float = field(default=0.0, compare=False)
    error: str | None = None
    artifact: bytes | None = field(default=None, compare=False, repr=False)

    def outcome(self) -> dict:
        """Everything but the wall times and the artifact bytes: equal on every backend."""
        d = self.to_dict()
        for key in ("seconds", "train_seconds"):
            d.pop(key)
        return d

    def to_dict(self) -> dict:
        return {"job": self.job.to_dict(), "train_total": self.train_total,
                "train_success": self.train_success, "unseen_success": self.unseen_success,
                "unseen_tried": self.unseen_tried,
                "instances": [o.to_dict() for o in self.instances],
                "guards": dict(self.guards), "dropped": {e: list(v) for e, v in self.dropped},
                "artifact_sha256": self.artifact_sha256, "seconds": round(self.seconds, 3),
                "train_seconds": round(self.train_seconds, 3), "error": self.error}


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


# --------------------------------------------------------------------------- suites


def examples_dir() -> Path:
    """The examples/ folder of a checkout (next to the package)."""
    return Path(__file__).resolve().parent.parent / "examples"


def _check_methods(methods: Sequence[str]) -> tuple[str, ...]:
    methods = tuple(methods)
    if not methods:
        raise SuiteError("no methods given")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise SuiteError(f"unknown method(s) {', '.join(unknown)}; available: {', '.join(METHODS)}")
    return methods


def suite_of(specs: Iterable[str | os.PathLike], methods: Sequence[str] = ("genrl",),
             seeds: int | Sequence[int] = 1, overrides: Mapping[str, object] | None = None,
             max_unseen: int | None = None, threads: int = 1) -> list[Job]:
    """Jobs for every spec x method x seed (seeds ``0..N-1`` for an int), in that order."""
    methods = _check_methods(methods)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise SuiteError("no seeds given")
    specs = [str(s) for s in specs]
    if not specs:
        raise SuiteError("no benchmarks given")
    ov = tuple(sorted((overrides or {}).items()))
    return [Job(spec, m, s, ov, max_unseen, threads) for spec in specs for m in methods for s in seed_list]


def default_suite(methods: Sequence[str] = ("genrl",), seeds: int | Sequence[int] = 5,
                  directory: str | os.PathLike | None = None,
                  overrides: Mapping[str, object] | None = None) -> list[Job]:
    """Every paper benchmark of ``examples/`` (sorted by name) at the spec's own settings:
    the examples the paper reports numbers for (``paper_results``); the other examples
    (the language's own, e.g. ``nreach_together``) are not benchmarks. A directory with no
    paper benchmark runs every spec in it."""
    folder = Path(directory) if directory else examples_dir()
    every = sorted(folder.glob("*.spec"))
    specs = [p for p in every if p.stem in PAPER_RESULTS] or every
    if not specs:
        raise SuiteError(f"no .spec files in {folder}")
    return suite_of(specs, methods, seeds, overrides)


def quick_suite(methods: Sequence[str] = ("genrl",), seeds: int | Sequence[int] = 1,
                directory: str | os.PathLike | None = None,
                overrides: Mapping[str, object] | None = None) -> list[Job]:
    """:data:`QUICK_BENCHMARKS` with :data:`QUICK_OVERRIDES` (then ``overrides``) and at most
    :data:`QUICK_MAX_UNSEEN` unseen instances: a few minutes on 2 cores."""
    folder = Path(directory) if directory else examples_dir()
    specs = [folder / f"{name}.spec" for name in QUICK_BENCHMARKS]
    missing = [str(p) for p in specs if not p.exists()]
    if missing:
        raise SuiteError(f"the quick suite's benchmarks are missing: {', '.join(missing)}")
    merged = dict(QUICK_OVERRIDES)
    merged.update(overrides or {})
    return suite_of(specs, methods, seeds, merged, max_unseen=QUICK_MAX_UNSEEN)


# --------------------------------------------------------------------------- one job


def _set_threads(n: int) -> None:
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def _train(method: str, ir, overrides: Mapping[str, object], seed: int, workdir: Path):
    """Train with ``method`` (any of ``learn.methods.REGISTRY``; its artifact is written by
    ``generator.train_to_artifact``): the generator, the artifact's path and the instances
    dropped per edge (GenRL's pre-processing; a baseline drops none)."""
    from spectrl_dsl.generator.generator import load_generator, train_to_artifact

    training, path = train_to_artifact(ir, workdir / f"generator.{method}.genrl",
                                       overrides=overrides, seed=seed, method=method)
    dropped = tuple((f"{k[0]}->{k[1]}", tuple(r.dropped)) for k, r in sorted(training.edges.items())
                    if r.dropped)
    return load_generator(path), path, dropped


#: method name -> trainer(ir, overrides, seed, workdir) -> (generator, artifact path, dropped),
#: one per method of the registry (``learn.methods``), in its order. A generator has
#: ``evaluate(i, rollouts, seed)``, ``guards`` and ``train_instances``.
#: ``functools.partial`` of a module-level function pickles, so spawn pools and Ray ship it.
METHODS: dict[str, Callable] = {name: functools.partial(_train, name) for name in methods.REGISTRY}


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, SpecError):
        d = exc.diagnostics[0] if exc.diagnostics else None
        return f"{d.code}: {d.message}" if d is not None else str(exc)
    return f"{type(exc).__name__}: {exc}"


def run_job(job: Job) -> JobResult:
    """Train ``job.spec`` with ``job.method`` and seed ``job.seed``, then evaluate every
    training instance and the spec's test instances. Never raises for a failing job:
    the result carries the error (a spec error, a bad setting, a training failure or,
    for a bug, the exception) and counts of 0. Top-level, so a ``spawn`` pool and Ray
    can ship it."""
    from spectrl_dsl.pipeline import compile_file

    start = time.perf_counter()
    _set_threads(int(job.threads))
    try:
        if job.method not in METHODS:
            raise SuiteError(f"unknown method {job.method!r}; available: {', '.join(METHODS)}")
        ir = compile_file(job.spec)
        if job.train is not None:   # the paper protocol's training rounds
            ir = protocols.with_training(ir, job.train)
        with tempfile.TemporaryDirectory(prefix="spectrl-bench-") as tmp:
            generator, path, dropped = METHODS[job.method](ir, dict(job.overrides), int(job.seed), Path(tmp))
            blob = Path(path).read_bytes()
            train_seconds = time.perf_counter() - start
            outcomes = _evaluate(generator, ir, job)
    except Exception as exc:  # noqa: BLE001 - a failing job is a result, not a crash of the suite
        return JobResult(job, error=_error_text(exc), seconds=time.perf_counter() - start)
    train = [o for o in outcomes if o.train]
    unseen = [o for o in outcomes if not o.train]
    guards = tuple(sorted((u, str(g)) for u, g in generator.guards.items()))
    return JobResult(job, train_total=len(train), train_success=sum(o.passed for o in train),
                     unseen_success=sum(o.passed for o in unseen), unseen_tried=len(unseen),
                     instances=tuple(outcomes), guards=guards, dropped=dropped,
                     artifact_sha256=hashlib.sha256(blob).hexdigest(),
                     seconds=time.perf_counter() - start, train_seconds=train_seconds,
                     artifact=blob)


def _evaluate(generator, ir, job: Job) -> list[InstanceOutcome]:
    from spectrl_dsl.generator.generator import evaluate_instances

    seed = int(job.seed)
    train_ids = sorted(ir.train.indices())
    train_set = set(train_ids)
    out: list[InstanceOutcome] = []
    # training instances (closed), then the spec's test ranges without the training ones
    requested = [(i, i) for i in train_ids] + [r for r in ir.test.ranges]
    unseen = 0
    # workers=1: the suite runs its jobs in parallel processes already
    for ev in evaluate_instances(generator, requested, seed=seed, workers=1):
        is_train = ev.index in train_set
        if not is_train:
            if job.max_unseen is not None and unseen >= job.max_unseen:
                break
            unseen += 1
        out.append(InstanceOutcome(ev.index, is_train, round(float(ev.success), 6), bool(ev.passed),
                                   tuple(ev.path), ev.error))
    return out


# --------------------------------------------------------------------------- backends


Progress = Callable[[int, int, JobResult], None]


def run_suite(jobs: Sequence[Job], job_fn: Callable[[Job], JobResult] = run_job,
              backend: str = "local", workers: int = 1, address: str | None = None,
              progress: Progress | None = None) -> list:
    """Run every job; the results in job order (``progress(done, total, result)`` as each
    finishes). ``job_fn`` must be a module-level function (it is pickled)."""
    jobs = list(jobs)
    workers = int(workers)
    if workers < 1:
        raise SuiteError(f"--jobs must be at least 1, got {workers}")
    if backend == "local":
        return _run_local(jobs, job_fn, workers, progress)
    if backend == "ray":
        return _run_ray(jobs, job_fn, workers, address, progress)
    raise SuiteError(f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")


def _run_local(jobs, job_fn, workers, progress):
    total = len(jobs)
    if workers == 1 or total <= 1:
        results = []
        for k, job in enumerate(jobs):
            results.append(job_fn(job))
            if progress:
                progress(k + 1, total, results[-1])
        return results
    slots: list = [None] * total
    # spawned, not daemonic: a job may fork workers of its own ($SPECTRL_TRAIN_WORKERS)
    with Pool(min(workers, total), start="spawn", daemon=False) as pool:
        index = {pool.submit(job_fn, job): k for k, job in enumerate(jobs)}
        done = 0
        while done < total:
            try:
                kind, task, result = pool.get()
            except WorkerDied:
                raise SuiteError("a worker process of the local pool died (out of memory, "
                                 "killed, or a script that starts the pool without an `if "
                                 "__name__ == '__main__':` guard); rerun with --jobs 1 to run "
                                 "in this process") from None
            if kind != "done":
                continue
            done += 1
            slots[index[task]] = result
            if progress:
                progress(done, total, result)
    return slots


def _import_ray():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        raise SuiteError("the Ray backend needs Ray: pip install 'spectrl_dsl[ray]' "
                         "(or pip install 'ray>=2.9'); the default backend is --backend local") from None
    return ray


def _run_ray(jobs, job_fn, workers, address, progress):
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, logging_level="WARNING", log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, logging_level="WARNING",
                         log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray"
            raise SuiteError(f"cannot start {where}: {exc}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(job_fn)
        refs = [task.remote(job) for job in jobs]
        index = {ref: k for k, ref in enumerate(refs)}
        slots: list = [None] * len(refs)
        pending = list(refs)
        done = 0
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                k = index[ref]
                slots[k] = ray.get(ref)
                done += 1
                if progress:
                    progress(done, len(refs), slots[k])
        return slots
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------- aggregation


@dataclass(frozen=True)
class Summary:
    """One benchmark x method over its seeds: medians (the paper's statistic) and the paper."""

    benchmark: str
    method: str
    seeds: tuple[int, ...]
    train_total: int
    train_success: tuple[int, ...]
    unseen_success: tuple[int, ...]
    seconds: tuple[float, ...]
    errors: tuple[str, ...]
    paper: PaperResult | None
    # protocol "paper" (``spectrl_dsl.protocols``): the counts above are those of the best
    # budget (``best_budget``, by the median over seeds of each budget: ``budget_medians``);
    # ``seed_best``: (seed, its own best budget, its unseen count there) per seed
    protocol: str = "ours"
    best_budget: int | None = None
    budget_medians: tuple[tuple[int, float | None], ...] = ()
    seed_best: tuple[tuple[int, int, int], ...] = ()

    @property
    def seed_best_median(self) -> float | None:
        """The median over seeds of each seed's best budget (protocol paper), or None."""
        return statistics.median(u for _, _, u in self.seed_best) if self.seed_best else None

    @property
    def ok_seeds(self) -> int:
        return len(self.train_success)

    @property
    def train_median(self) -> float | None:
        return statistics.median(self.train_success) if self.train_success else None

    @property
    def unseen_median(self) -> float | None:
        return statistics.median(self.unseen_success) if self.unseen_success else None

    @property
    def seconds_median(self) -> float | None:
        return statistics.median(self.seconds) if self.seconds else None

    def to_dict(self) -> dict:
        return {"benchmark": self.benchmark, "method": self.method, "seeds": list(self.seeds),
                "train_total": self.train_total, "train_success": list(self.train_success),
                "unseen_success": list(self.unseen_success),
                "train_median": self.train_median, "unseen_median": self.unseen_median,
                "seconds": [round(s, 3) for s in self.seconds],
                "seconds_median": None if self.seconds_median is None else round(self.seconds_median, 3),
                "errors": list(self.errors),
                "paper": self.paper.to_dict() if self.paper else None,
                "protocol": self.protocol, "best_budget": self.best_budget,
                "budget_medians": [list(bm) for bm in self.budget_medians],
                "seed_best": [{"seed": k, "budget": b, "unseen": u} for k, b, u in self.seed_best],
                "seed_best_median": self.seed_best_median}


#: The paper's method each method is measured against (``learn.methods.Method.paper``):
#: where the paper has no column of its own (genrl-ir: GenRL's generator with other edge
#: policies), its counterpart's.
PAPER_COUNTERPART = {name: m.paper for name, m in methods.REGISTRY.items()}


def aggregate(results: Sequence[JobResult]) -> list[Summary]:
    """Per benchmark, method and protocol (in the order they first appear): medians over the
    seeds that ran without error; failed seeds are listed in ``errors``. Protocol ``paper``:
    those of the best budget (``protocols.best_budget``), with each seed's own best beside."""
    groups: dict[tuple[str, str, str], list[JobResult]] = {}
    for r in results:
        groups.setdefault((r.job.benchmark, r.job.method, r.job.protocol), []).append(r)
    out = []
    for (bench, method, protocol), rs in groups.items():
        extra: dict = {}
        if protocol == "paper":
            budget, chosen = protocols.best_budget(rs)
            extra = {"protocol": protocol, "best_budget": budget,
                     "budget_medians": tuple(protocols.budget_medians(rs)),
                     "seed_best": tuple((r.job.seed, r.job.budget, r.unseen_success)
                                        for r in protocols.best_per_seed(rs) if r.error is None)}
            rs = chosen or protocols.best_per_seed(rs)
        good = [r for r in rs if r.error is None]
        total = max((r.train_total for r in good), default=0)
        out.append(Summary(**extra,
            benchmark=bench, method=method, seeds=tuple(r.job.seed for r in rs), train_total=total,
            train_success=tuple(r.train_success for r in good),
            unseen_success=tuple(r.unseen_success for r in good),
            seconds=tuple(r.seconds for r in good),
            errors=tuple(f"seed {r.job.seed}: {r.error}" for r in rs if r.error is not None),
            paper=paper_result(bench, PAPER_COUNTERPART.get(method, method), total or None)))
    return out


def _num(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not x.is_integer():
        return f"{x:.1f}"
    return str(int(x))


def _not_applicable(s: Summary) -> bool:
    """Every job of ``s`` was refused before training: the method does not apply."""
    return bool(s.errors) and len(s.errors) == len(s.seeds) and all(
        "MethodNotApplicable: " in e for e in s.errors)


def _train_cell(s: Summary) -> str:
    if s.train_median is None:
        return "n/a" if _not_applicable(s) else "error"
    m = s.train_median
    return f"All ({s.train_total})" if m == s.train_total and s.train_total else f"{_num(m)}/{s.train_total}"


def _time(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    if seconds < 60:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min"


def markdown_table(summaries: Sequence[Summary]) -> str:
    """The results table: measured medians beside the paper's numbers; the protocol of each
    row (``protocols.protocol_cell``: for ``paper``, the best budget and each budget's median)."""
    lines = ["| Benchmark | Method | Seeds | Train (median) | Unseen (median) | Unseen per seed "
             "| Protocol | Paper train | Paper unseen | Paper source | Wall time (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        paper = s.paper
        per_seed = ", ".join(str(u) for u in s.unseen_success) or "-"
        if _not_applicable(s):
            per_seed = "- (the method does not apply)"
        elif s.errors:
            per_seed += f" ({len(s.errors)} failed)"
        paper_train = "-" if paper is None else (
            paper.train_text + (f" (of {paper.train_size})" if paper.train_size != s.train_total else ""))
        lines.append("| " + " | ".join([
            s.benchmark, s.method, str(len(s.seeds)), _train_cell(s), _num(s.unseen_median), per_seed,
            protocols.protocol_cell(s), paper_train, "-" if paper is None else str(paper.unseen),
            "-" if paper is None else paper.source, _time(s.seconds_median)]) + " |")
    return "\n".join(lines) + "\n"


def machine_info() -> dict:
    import numpy
    import torch

    from spectrl_dsl import __version__

    return {"platform": platform.platform(), "python": platform.python_version(),
            "cpus": os.cpu_count(), "spectrl_dsl": __version__, "torch": torch.__version__,
            "numpy": numpy.__version__}


def write_report(results: Sequence[JobResult], summaries: Sequence[Summary],
                 out_dir: str | os.PathLike, meta: Mapping[str, object] | None = None,
                 artifacts: bool = True) -> dict[str, Path]:
    """``results.json`` (meta, every job, the summaries), ``results.md`` (the table, the
    failures, the meta) and, with ``artifacts``, each job's artifact under
    ``artifacts/<benchmark>-<method>-seed<k>.genrl``. Returns the paths written."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SuiteError(f"cannot create {out}: {exc.strerror or exc}") from None
    meta = dict(meta or {})
    written: dict[str, Path] = {}
    if artifacts:
        folder = out / "artifacts"
        for r in results:
            if r.artifact is not None:
                folder.mkdir(exist_ok=True)
                path = folder / f"{r.job.benchmark}-{r.job.method}-seed{r.job.seed}{r.job.tag}.genrl"
                path.write_bytes(r.artifact)
                written[f"artifact:{r.job.label}"] = path
    doc = {"meta": meta, "summaries": [s.to_dict() for s in summaries],
           "jobs": [r.to_dict() for r in results]}
    json_path = out / "results.json"
    json_path.write_text(json.dumps(doc, indent=2, sort_keys=False, allow_nan=False) + "\n")
    written["json"] = json_path
    md = ["# spectrl bench", "", markdown_table(summaries)]
    failures = [(s, e) for s in summaries for e in s.errors]
    if failures:
        md += ["## Failed jobs", ""] + [f"- {s.benchmark}/{s.method} {e}" for s, e in failures] + [""]
    if meta:
        md += ["## Run", ""] + [f"- {k}: {v}" for k, v in meta.items()] + [""]
    md_path = out / "results.md"
    md_path.write_text("\n".join(md))
    written["markdown"] = md_path
    return written


def total_seconds(results: Iterable[JobResult]) -> float:
    return math.fsum(r.seconds for r in results)
