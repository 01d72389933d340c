"""``spectrl bench``: run the benchmark suite and report it beside the paper's numbers.

    spectrl bench                                  # every examples/*.spec, genrl, 5 seeds
    spectrl bench --quick                          # the CI suite (a few minutes on 2 cores)
    spectrl bench --suite examples/choice.spec --methods genrl --seeds 3 --jobs 2
    spectrl bench --backend ray --address ray://head:10001 -o build/bench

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
from .common import EXIT_OK, EXIT_SPEC, UserError, set_option, traceback_option

__all__ = ["bench_command"]


def _methods_option(ctx, param, value: str):
    names = tuple(m.strip() for m in value.split(",") if m.strip())
    if not names:
        raise click.BadParameter("no method given; e.g. --methods genrl", ctx=ctx, param=param)
    unknown = [m for m in names if m not in METHODS]
    if unknown:
        raise click.BadParameter(f"unknown method(s) {', '.join(unknown)}; available: "
                                 f"{', '.join(METHODS)}", ctx=ctx, param=param)
    return tuple(dict.fromkeys(names))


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
              help=f"Comma-separated methods ({', '.join(REGISTRY)}).")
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
@traceback_option
def bench_command(suites, quick, methods, seeds, workers, backend, address, overrides, output_dir,
                  as_json, quiet) -> int:
    """Train and evaluate benchmarks for each method and seed; the medians beside the paper's."""
    ctx = click.get_current_context()
    if address and backend != "ray":
        raise click.BadParameter("--address needs --backend ray", ctx=ctx, param_hint="'--address'")
    jobs = _jobs_for(tuple(suites), quick, methods, seeds, overrides, ctx)
    workers = workers or os.cpu_count() or 1
    if not quiet:
        click.echo(f"{len(jobs)} job(s) on the {backend} backend"
                   + (f" at {address}" if address else f", {min(workers, len(jobs))} at a time"), err=True)

    def progress(done: int, total: int, result) -> None:
        if quiet:
            return
        what = (f"error: {result.error}" if result.error else
                f"train {result.train_success}/{result.train_total}, unseen {result.unseen_success}")
        click.echo(f"[{done}/{total}] {result.job.label}: {what} ({result.seconds:.0f} s)", err=True)

    start = time.perf_counter()
    try:
        results = run_suite(jobs, backend=backend, workers=workers, address=address, progress=progress)
    except SuiteError as err:
        raise UserError(str(err)) from None
    wall = time.perf_counter() - start
    summaries = aggregate(results)
    meta = {"command": "spectrl " + " ".join(sys.argv[1:]) if sys.argv[1:] else "spectrl bench",
            "backend": backend, "jobs_at_once": workers, "address": address,
            "wall_seconds": round(wall, 1), "jobs": len(jobs), **machine_info()}
    try:
        written = write_report(results, summaries, output_dir, meta)
    except (SuiteError, OSError) as err:
        raise UserError(f"cannot write the report: {err}") from None
    if as_json:
        click.echo(json.dumps({"meta": meta, "summaries": [s.to_dict() for s in summaries]}, indent=2))
    else:
        click.echo(markdown_table(summaries), nl=False)
        click.echo(f"\n{len(jobs)} job(s) in {wall:.0f} s ({backend} backend)")
    if not quiet:
        click.echo(f"wrote {written['markdown']} and {written['json']}", err=True)
    failed = [r for r in results if r.error is not None]
    if failed:
        for r in failed:
            click.echo(f"error: {r.job.label}: {r.error}", err=True)
        return EXIT_SPEC
    return EXIT_OK
