"""``spectrl bench``: run the benchmark suite and report it beside the paper's numbers.

    spectrl bench                                  # every examples/*.spec, genrl, 5 seeds
    spectrl bench --quick                          # the CI suite (a few minutes on 2 cores)
    spectrl bench --suite examples/choice.spec --methods genrl --seeds 3 --jobs 2
    spectrl bench --backend ray --address ray://head:10001 -o build/bench
    spectrl bench --suite examples/reach_goal.spec --methods genrl-ir,sb3 --seeds 1
                                                   # + PPO/SAC per unseen instance (sb3_baseline.py)
    spectrl bench --protocol paper --methods genrl --seeds 3 --budgets 200,600,1000 --dry-run

A thin shell over ``spectrl_dsl.suite``: the jobs (benchmark x method x seed)
run on the local process pool (``--jobs N``) or on Ray (``--backend ray``);
the results are the same either way. Writes ``DIR/results.json``,
``DIR/results.md`` and every job's artifact under ``DIR/artifacts/``; prints the
Markdown table (``--json``: the summaries as JSON) on stdout, one line per
finished job on stderr. Exit 0 when every job ran, 1 when one failed (the
report lists why), 2 for a usage error.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import click

from ..learn.methods import REGISTRY
from ..suite import (METHODS, SuiteError, aggregate, default_suite, machine_info, markdown_table,
                     quick_suite, run_suite, suite_of, write_report)
from ..protocols import BUDGET_SETTINGS, DEFAULT_PROTOCOL, PROTOCOLS, describe_jobs, paper_jobs
from ..sb3_baseline import (ALGOS, BASELINES, DEFAULT_INSTANCES, DEFAULT_MAX_STEPS, Sb3Result,
                            bench_sb3_jobs, require_sb3, run_bench_job, sb3_table,
                            write_sb3_report)
from .common import EXIT_OK, EXIT_SPEC, UserError, set_option, traceback_option

__all__ = ["bench_command"]


def _methods_option(ctx, param, value: str):
    names = tuple(m.strip() for m in value.split(",") if m.strip())
    if not names:
        raise click.BadParameter("no method given; e.g. --methods genrl", ctx=ctx, param=param)
    unknown = [m for m in names if m not in METHODS and m not in BASELINES]
    if unknown:
        raise click.BadParameter(f"unknown method(s) {', '.join(unknown)}; available: "
                                 f"{', '.join((*METHODS, *BASELINES))}", ctx=ctx, param=param)
    return tuple(dict.fromkeys(names))


def _algos_option(ctx, param, value: str):
    names = tuple(dict.fromkeys(a.strip() for a in value.split(",") if a.strip()))
    unknown = [a for a in names if a not in ALGOS]
    if unknown or not names:
        raise click.BadParameter(f"unknown sb3 algorithm(s) {', '.join(unknown) or '(none)'}; "
                                 f"available: {', '.join(ALGOS)}", ctx=ctx, param=param)
    return names


def _budgets_option(ctx, param, value):
    if value is None:
        return None
    try:
        budgets = tuple(int(b) for b in value.split(",") if b.strip())
    except ValueError:
        raise click.BadParameter(f"expected comma-separated iteration counts, got {value!r}",
                                 ctx=ctx, param=param) from None
    if not budgets or min(budgets) < 1:
        raise click.BadParameter("budgets are iteration counts of at least 1", ctx=ctx, param=param)
    return tuple(dict.fromkeys(budgets))


def _jobs_for(suites: tuple[str, ...], quick: bool, methods, seeds, overrides, ctx):
    names = list(suites) or ["default"]
    if quick:
        names = ["quick"] + [n for n in names if n not in ("default", "quick")]
    jobs, files = [], []
    for name in names:
        if name not in ("default", "quick"):
            path = Path(name)
            if not path.is_file():
                raise click.BadParameter(f"{name!r} is neither 'default', 'quick' nor a .spec file",
                                         ctx=ctx, param_hint="'--suite'")
            files.append(str(path))
    try:
        for name in names:
            if name == "default":
                jobs += default_suite(methods, 5 if seeds is None else seeds, overrides=overrides)
            elif name == "quick":
                jobs += quick_suite(methods, 1 if seeds is None else seeds, overrides=overrides)
        if files:
            jobs += suite_of(files, methods, 5 if seeds is None else seeds, overrides)
    except SuiteError as err:
        raise UserError(str(err)) from None
    seen, unique = set(), []
    for job in jobs:  # a benchmark named twice runs once
        if job not in seen:
            seen.add(job)
            unique.append(job)
    return unique


@click.command("bench")
@click.option("--suite", "suites", multiple=True, metavar="default|quick|FILE",
              help="What to run: 'default' (every examples/*.spec), 'quick' (the CI suite) or "
                   ".spec files; repeatable. Default: default.")
@click.option("--quick", is_flag=True, help="Run the quick suite (same as --suite quick).")
@click.option("--methods", default="genrl", callback=_methods_option, show_default=True,
              help=f"Comma-separated methods ({', '.join(REGISTRY)}) and baselines "
                   f"({', '.join(BASELINES)}: stable-baselines3 per unseen instance).")
@click.option("--seeds", type=click.IntRange(min=1), default=None,
              help="Seeds 0..N-1 per benchmark and method (default 5, the paper's; 1 for --quick).")
@click.option("--jobs", "workers", type=click.IntRange(min=1), default=None,
              help="Jobs run at once (default: the number of CPUs).")
@click.option("--backend", type=click.Choice(["local", "ray"]), default="local", show_default=True,
              help="local: a process pool; ray: Ray tasks (pip install 'spectrl_dsl[ray]').")
@click.option("--address", default=None, metavar="ADDR",
              help="With --backend ray: the address of an existing Ray cluster "
                   "(default: start a local Ray with --jobs CPUs).")
@click.option("--set", "overrides", multiple=True, callback=set_option, metavar="KEY=VALUE",
              help="Override a learn setting in every job (e.g. --set iterations=50); repeatable.")
@click.option("-o", "--output-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("build/bench"), show_default=True,
              help="Where results.json, results.md and the artifacts go.")
@click.option("--json", "as_json", is_flag=True, help="Print the summaries as JSON on stdout.")
@click.option("-q", "--quiet", is_flag=True, help="No per-job lines on stderr.")
@click.option("--protocol", type=click.Choice(PROTOCOLS), default=DEFAULT_PROTOCOL, show_default=True,
              help="ours: each spec's own train/test sets and settings; paper: the GenRL paper's "
                   "training rounds (0, 1, 3, 5, ...) and the best of its iteration budgets "
                   "(spectrl_dsl/protocols.py).")
@click.option("--budgets", callback=_budgets_option, default=None, metavar="N,N,...",
              help="With --protocol paper: the iteration budgets (iterations and "
                   "kappa_iterations) to try (default: the paper's per row, 200-1000 or 100-500).")
@click.option("--dry-run", is_flag=True, help="List the jobs (training and unseen sets, "
              "overrides) and exit without running them.")
@click.option("--sb3-instances", type=click.IntRange(min=1), default=DEFAULT_INSTANCES,
              show_default=True, help="With --methods sb3: the first K unseen instances per benchmark.")
@click.option("--sb3-steps", type=click.IntRange(min=1), default=DEFAULT_MAX_STEPS,
              show_default=True, help="With --methods sb3: the env-step budget of each run.")
@click.option("--sb3-algos", default=",".join(ALGOS), callback=_algos_option, show_default=True,
              help="With --methods sb3: the stable-baselines3 algorithms.")
@traceback_option
def bench_command(suites, quick, methods, seeds, workers, backend, address, overrides, output_dir,
                  as_json, quiet, protocol, budgets, dry_run, sb3_instances, sb3_steps,
                  sb3_algos) -> int:
    """Train and evaluate benchmarks for each method and seed; the medians beside the paper's."""
    ctx = click.get_current_context()
    if address and backend != "ray":
        raise click.BadParameter("--address needs --backend ray", ctx=ctx, param_hint="'--address'")
    if budgets and protocol != "paper":
        raise click.BadParameter("--budgets needs --protocol paper", ctx=ctx, param_hint="'--budgets'")
    fixed = sorted(k for k in overrides if k in BUDGET_SETTINGS)
    if protocol == "paper" and fixed:
        raise click.BadParameter(f"--protocol paper sets {' and '.join(BUDGET_SETTINGS)} per budget; "
                                 f"use --budgets instead of --set {fixed[0]}", ctx=ctx,
                                 param_hint="'--set'")
    trainers = tuple(m for m in methods if m in METHODS)
    if "sb3" in methods and protocol != "ours":
        raise click.BadParameter("the sb3 baseline runs with --protocol ours (the spec's own "
                                 "unseen instances)", ctx=ctx, param_hint="'--methods'")
    jobs = _jobs_for(tuple(suites), quick, trainers, seeds, overrides, ctx) if trainers else []
    if protocol == "paper":
        jobs = paper_jobs(jobs, budgets)
    sb3 = []
    if "sb3" in methods:
        try:
            require_sb3()
            sb3 = bench_sb3_jobs(jobs or _jobs_for(tuple(suites), quick, tuple(METHODS)[:1], seeds,
                                                   overrides, ctx),
                                 sb3_instances, sb3_algos, sb3_steps)
        except SuiteError as err:
            raise UserError(str(err)) from None
    if dry_run:
        try:
            click.echo(describe_jobs(jobs), nl=False)
        except SuiteError as err:
            raise UserError(str(err)) from None
        for job in sb3:
            click.echo(f"{job.label}: {job.algo} from scratch, at most {job.max_steps} steps")
        click.echo(f"{len(jobs) + len(sb3)} job(s), protocol {protocol} (dry run: nothing ran)")
        return EXIT_OK
    jobs = jobs + sb3
    workers = workers or os.cpu_count() or 1
    if not quiet:
        click.echo(f"{len(jobs)} job(s) on the {backend} backend"
                   + (f" at {address}" if address else f", {min(workers, len(jobs))} at a time"), err=True)

    def progress(done: int, total: int, result) -> None:
        if quiet:
            return
        what = (result.describe() if isinstance(result, Sb3Result) else
                f"error: {result.error}" if result.error else
                f"train {result.train_success}/{result.train_total}, unseen {result.unseen_success}")
        click.echo(f"[{done}/{total}] {result.job.label}: {what} ({result.seconds:.0f} s)", err=True)

    start = time.perf_counter()
    try:
        # the baseline's jobs share the pool: run_bench_job runs either kind
        results = run_suite(jobs, **({"job_fn": run_bench_job} if sb3 else {}), backend=backend,
                            workers=workers, address=address, progress=progress)
    except SuiteError as err:
        raise UserError(str(err)) from None
    wall = time.perf_counter() - start
    sb3_results = [r for r in results if isinstance(r, Sb3Result)]
    results = [r for r in results if not isinstance(r, Sb3Result)]
    summaries = aggregate(results)
    meta = {"command": "spectrl " + " ".join(sys.argv[1:]) if sys.argv[1:] else "spectrl bench",
            "protocol": protocol, "backend": backend, "jobs_at_once": workers, "address": address,
            "wall_seconds": round(wall, 1), "jobs": len(jobs), **machine_info()}
    try:
        written = write_report(results, summaries, output_dir, meta)
        if sb3:
            written.update(write_sb3_report(sb3_results, results, output_dir))
    except (SuiteError, OSError) as err:
        raise UserError(f"cannot write the report: {err}") from None
    if as_json:
        doc = {"meta": meta, "summaries": [s.to_dict() for s in summaries]}
        if sb3:
            doc["sb3"] = [r.to_dict() for r in sb3_results]
        click.echo(json.dumps(doc, indent=2))
    else:
        if results:
            click.echo(markdown_table(summaries), nl=False)
        if sb3:
            click.echo(("\n" if results else "") + sb3_table(sb3_results, results), nl=False)
        click.echo(f"\n{len(jobs)} job(s) in {wall:.0f} s ({backend} backend)")
    if not quiet:
        click.echo(f"wrote {written['markdown']} and {written['json']}", err=True)
    failed = [r for r in (*results, *sb3_results) if r.error is not None]
    if failed:
        for r in failed:
            click.echo(f"error: {r.job.label}: {r.error}", err=True)
        return EXIT_SPEC
    return EXIT_OK
