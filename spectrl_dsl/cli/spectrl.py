"""``spectrl``: train, evaluate and draw policy generators (run, train, eval, render).

A thin shell over the library: ``pipeline.compile_file``,
``generator.train_to_artifact``, ``generator.load_generator`` and
``generator.evaluate_instances``. Tables go to stdout (``--json``: one JSON
document instead), progress bars to stderr (only on a terminal, never with
``-q``). Exit codes (``cli/common.py``): 0 ok, 1 a spec, artifact or training
problem, 2 usage (a bad flag, instance range or ``--set``), 70 internal error,
130 interrupted by Ctrl-C, 143 by SIGTERM (a checkpoint is saved; ``--resume``
continues).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from .. import __version__, interrupts
from .. import api as _api
from ..catalog import LEARN_SETTINGS
from ..diagnostics import SpecError
from ..learn import methods
from ..learn.settings import SettingError
from ..learn.training import TrainingError, TrainingInterrupted
from ..pool import default_workers, usable_cpus
from .bench_cmd import bench_command
from .common import (EXIT_OK, EXIT_SPEC, UserError, artifact_output_file, check_output_path,
                     interrupted_exit, main_shell, run, set_option, traceback_option)
from .export_cmd import export_command
from .instances import Ranges, parse_instances
from .plot_cmd import plot_command
from .progress import ProgressUI, progress_mode

__all__ = ["cli", "main", "parse_instances", "Ranges"]

def _instances_option(ctx, param, value):
    if value is None:
        return None
    try:
        return parse_instances(value)
    except ValueError as err:
        raise click.BadParameter(str(err), ctx=ctx, param=param) from None


def _group_paths(per_instance: dict[int, tuple[str, ...]]) -> list[tuple[str, tuple[str, ...]]]:
    """One drawing label per distinct path, naming its instances as runs:
    ``instances 0..4, 7: v0 -> v1 -> v3`` reads better than one line per instance."""
    by_path: dict[tuple[str, ...], list[int]] = {}
    for i in sorted(per_instance):
        by_path.setdefault(per_instance[i], []).append(i)
    out = []
    for path, members in sorted(by_path.items(), key=lambda kv: kv[1][0]):
        runs: list[tuple[int, int]] = []
        for i in members:
            if runs and i == runs[-1][1] + 1:
                runs[-1] = (runs[-1][0], i)
            else:
                runs.append((i, i))
        word = "instance" if len(members) == 1 else "instances"
        out.append((f"{word} {_ranges_text(runs)}", path))
    return out


def _runs(indices) -> Ranges:
    """Sorted indices as runs of consecutive ones: ``[3, 4, 5, 9]`` -> ``((3, 5), (9, 9))``."""
    runs: list[tuple[int, int]] = []
    for i in sorted(indices):
        if runs and i == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], i)
        else:
            runs.append((i, i))
    return tuple(runs)


def _ranges_text(ranges: Ranges) -> str:
    return ", ".join(f"{a}" if a == b else f"{a}.." if b is None else f"{a}..{b}" for a, b in ranges)


# --------------------------------------------------------------------------- progress


def _progress_enabled(quiet: bool, as_json: bool) -> str | None:
    """The progress display on stderr (cli/progress.py): rich bars on a terminal, a plain
    line every 10 s otherwise, nothing with ``-q``."""
    return progress_mode(quiet)


# --------------------------------------------------------------------------- shared steps


#: The default method of ``spectrl run``/``train`` (``api.DEFAULT_METHOD``).
DEFAULT_METHOD = _api.DEFAULT_METHOD
_default_artifact = _api.default_artifact


def _refuse_artifact_as_spec(spec_file: Path) -> None:
    """``spectrl run build/x.genrl``: an artifact (a zip file) given where a spec belongs."""
    try:
        with open(spec_file, "rb") as handle:
            head = handle.read(4)
    except OSError:
        return  # compile_file reports it
    if head == b"PK\x03\x04":
        raise UserError(f"{spec_file} is a policy-generator artifact, not a .spec file; "
                        f"evaluate it with `spectrl eval {spec_file}` (or draw it with "
                        f"`spectrl render` / `spectrl plot`)")


def _train_workers(jobs: int | None) -> int:
    """``--jobs``, else ``$SPECTRL_TRAIN_WORKERS``, else one per usable CPU."""
    return jobs if jobs is not None else default_workers(usable_cpus())


def _train(spec_file: Path, output: Path | None, seed, overrides, retrain: bool, resume: bool,
           quiet: bool, as_json: bool, reuse: bool, method: str = DEFAULT_METHOD,
           log_dir: Path | None = None, show_guards: bool = True,
           jobs: int | None = None, force: bool = False) -> tuple[Path, dict]:
    """``api.train_artifact`` with progress bars, notes on stderr and CLI errors. An
    ``output`` (``-o``) that holds anything but an artifact of this spec, method and
    settings is refused before any training unless ``force`` (:func:`_overwrite_problem`);
    the default path is replaced as it always was."""
    from ..pipeline import compile_file

    _refuse_artifact_as_spec(spec_file)
    if resume and methods.resume_problem(method):
        raise click.UsageError(methods.resume_problem(method))
    ir = compile_file(spec_file)
    path = _default_artifact(spec_file, method) if output is None else output
    workers = _train_workers(jobs)
    return _train_compiled(ir, spec_file, path, seed, overrides, retrain, resume, quiet,
                           as_json, reuse, method, log_dir, show_guards, workers,
                           guard_output=output is not None, force=force)


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:   # e.g. a name too long: the output check says so
        return False


def _json_value(value) -> str:
    return json.dumps(list(value) if isinstance(value, tuple) else value)


def _overwrite_problem(path: Path, ir, settings: dict, method: str) -> str | None:
    """Why ``-o PATH`` is not overwritten without ``--force``, as the rest of a sentence
    that begins with PATH; None when it may be: PATH does not exist, is empty, or holds the
    artifact of the same spec text, method and settings (seed included: what ``run``
    reuses). Reads PATH as hostile (``generator.read_artifact``)."""
    from ..generator.artifact import ArtifactError, read_artifact, sha256_text

    try:
        if not path.is_file() or path.stat().st_size == 0:
            return None
    except OSError:   # e.g. a name too long: check_output_path says so
        return None
    try:
        manifest, _ = read_artifact(path)
    except ArtifactError as err:
        return (f"is {err.problem}" if err.problem.startswith("not a policy-generator artifact")
                else f"is not a policy-generator artifact spectrl can read ({err.problem})")
    except OSError as err:
        return f"cannot be read ({err.strerror or err})"
    if manifest.get("kind") == "checkpoint":
        return "is a training checkpoint, not a policy generator"
    spec = manifest.get("spec") if isinstance(manifest.get("spec"), dict) else {}
    problems = []
    if spec.get("sha256") != sha256_text(ir.source or ""):
        theirs, ours = spec.get("filename"), Path(ir.filename or "").name
        problems.append(f"another version of {ours}" if theirs == ours and ours else
                        f"another spec ({theirs})" if isinstance(theirs, str) and theirs else
                        "another spec")
    trained_with = manifest.get("method", "genrl")
    if trained_with != method:
        problems.append(f"method {trained_with} (this run: {method})")
    if not problems:
        recorded = manifest.get("hyperparameters")
        recorded = recorded if isinstance(recorded, dict) else {}
        changed = [k for k in sorted(set(recorded) | set(settings))
                   if k not in recorded or k not in settings
                   or _json_value(recorded[k]) != _json_value(settings[k])]
        shown = [f"{k} = {_json_value(recorded[k]) if k in recorded else '(unset)'} "
                 f"(this run: {_json_value(settings[k]) if k in settings else '(unset)'})"
                 for k in changed[:3]]
        if changed:
            problems.append("other settings: " + ", ".join(shown)
                            + (f" and {len(changed) - 3} more" if len(changed) > 3 else ""))
    if not problems:
        return None
    return "holds the policy generator of " + "; ".join(problems)


def _with_warnings(ui, quiet: bool):
    """The progress callback with the training's warnings (what the method does not observe
    as the spec writes it, before any edge trains) printed on stderr, unless ``-q``."""
    def report(event) -> None:
        if getattr(event, "kind", None) == "warning":
            if not quiet:
                click.echo(f"warning: {event.label}", err=True)
            return
        ui(event)
    return report


def _train_compiled(ir, spec_file: Path, path: Path, seed, overrides, retrain: bool,
                    resume: bool, quiet: bool, as_json: bool, reuse: bool, method: str,
                    log_dir: Path | None, show_guards: bool, workers: int,
                    guard_output: bool = False, force: bool = False) -> tuple[Path, dict]:
    # torch's import, cut half-way by a signal, can abort the interpreter (cli/entry.py)
    with interrupts.shielded():
        import spectrl_dsl.generator.artifact  # noqa: F401 - torch, numpy, safetensors

    genrl_like = methods.get(method).family == "genrl"
    try:
        effective = _api.train_settings(ir, method, overrides, seed)
    except SettingError as err:
        raise click.UsageError(str(err)) from None
    if guard_output:
        # Before anything is created or trained: -o must not replace another spec's (or
        # settings') artifact, or a file that is no artifact, unless --force says so.
        problem = _overwrite_problem(path, ir, effective, method)
        if problem is not None:
            if not force:
                raise UserError(f"{path} {problem}; --force overwrites it (or give -o "
                                f"another file)")
            reuse = False   # nothing there to reuse: train, then replace it
    say = (lambda *a: None) if quiet or as_json else (lambda m: click.echo(m, err=True))
    made_log_dir = log_dir is not None and not Path(log_dir).exists()
    if log_dir is not None:
        # Before any training, like the output: a log that cannot be written must not cost the run.
        check_output_path(Path(log_dir) / "iterations.csv")
    try:
        with ProgressUI(_progress_enabled(quiet, as_json)) as ui:
            # Before any training (before_training, then the environment probe): an output
            # that cannot be written, or an environment whose states overflow, must not
            # cost the run.
            outcome = _api.train_artifact(
                ir, path, method=method, settings=overrides, seed=seed,
                progress=_with_warnings(ui, quiet),
                resume=resume, reuse=reuse and not retrain, log_dir=log_dir,
                workers=workers,
                before_training=lambda: check_output_path(path, ".ckpt"))
    except _api.EnvironmentProblem as err:
        raise UserError(str(err)) from None
    except TrainingInterrupted as stop:
        ckpt = getattr(stop, "checkpoint", None)
        if ckpt is None:
            click.echo(f"interrupted after {len(stop.completed)} finished edge(s); no checkpoint "
                       f"(a baseline is trained again)", err=True)
        else:
            partial = getattr(stop, "partial", {}) or {}
            within = (f" and {len(partial)} edge(s) in progress" if partial else "")
            click.echo(f"interrupted after {len(stop.completed)} finished edge(s){within}; "
                       f"checkpoint saved to {ckpt}; continue with --resume", err=True)
        raise click.exceptions.Exit(interrupted_exit()) from None
    except TrainingError as err:
        raise UserError(f"training failed: {err}") from None
    if not outcome.trained:
        if made_log_dir:   # the check above made it; nothing was written there
            try:
                Path(log_dir).rmdir()
            except OSError:
                pass
        say(f"reusing {path} (same spec, method, settings and seed; --retrain to train again)"
            + (f"; nothing trained, so no curves in {log_dir}" if log_dir is not None else ""))
        return path, {"trained": False, "seconds": 0.0, "method": method}
    training, written, seconds = outcome.training, outcome.artifact, outcome.seconds
    if log_dir is not None:
        say(f"training curves in {log_dir}")
    say(f"trained {spec_file} in {seconds:.1f} s -> {written}")
    if show_guards:  # `run` prints them above its table
        for u, guard in sorted(training.guards.items()):
            say(f"guard at {u}: {guard}")
    dropped = {f"{k[0]}->{k[1]}": list(r.dropped) for k, r in training.edges.items() if r.dropped}
    for edge, insts in dropped.items():
        say(f"edge {edge}: dropped training instances {insts} (infeasible)")
    fallbacks = {f"{k[0]}->{k[1]}": dict(r.safety_fallback)
                 for k, r in getattr(training, "edges", {}).items()
                 if getattr(r, "safety_fallback", None)}
    for edge, f in fallbacks.items():
        say(f"edge {edge}: instance 0's base policy succeeded in {f['penalty_success']:.2f} of "
            f"its rollouts; trained once more with safety_penalty = 0: "
            f"{f['dirl_success']:.2f}; kept the "
            + ("second" if f["kept"] == "dirl" else "first"))
    templates = {f"{k[0]}->{k[1]}": getattr(r, "template", "full")
                 for k, r in getattr(training, "edges", {}).items()}
    template_fallbacks = {f"{k[0]}->{k[1]}": dict(r.template_fallback)
                          for k, r in getattr(training, "edges", {}).items()
                          if getattr(r, "template_fallback", None)}
    if genrl_like:
        layout = getattr(training, "layout", None)
        if layout is not None:
            say(f"method genrl-ir: the edge policies observe {layout.describe()} "
                f"({training.shape.family} family)")
        for edge, template in templates.items():
            note = ""
            f = template_fallbacks.get(edge)
            if f:
                note = (f"; the {f['requested']} template left a training instance at "
                        f"{f['requested_worst']:.2f}, the full one at {f['full_worst']:.2f}: kept "
                        f"{f['kept']}")
            say(f"edge {edge}: kappa template {template}{note}")
    return written, {"trained": True, "seconds": round(seconds, 3), "dropped": dropped,
                     "safety_fallback": fallbacks, "method": method,
                     "kappa_templates": templates, "template_fallback": template_fallbacks}


def _evaluate(artifact: Path, instances: Ranges | None, rollouts, seed, quiet: bool,
              as_json: bool, info: dict | None = None, rollout_all: bool = False,
              summary_form: bool | None = None) -> int:
    from ..generator.generator import evaluate_instances, load_generator
    from ..generator.validate import rollout_budget_error

    generator = load_generator(artifact)
    if instances is None:
        instances = tuple(generator.ir.train.ranges) + tuple(generator.ir.test.ranges)
    too_many = rollout_budget_error(rollouts or generator.settings["rollouts"],
                                    generator.settings["test_horizon"])
    if too_many:
        raise click.BadParameter(too_many, param_hint="--rollouts")
    results = []
    open_range = any(b is None for _, b in instances)
    total = None if open_range else len({i for a, b in instances for i in range(a, b + 1)})
    with ProgressUI(_progress_enabled(quiet, as_json)) as ui:
        ui.add_task("evaluate", "evaluate", total)
        for result in evaluate_instances(generator, instances, rollouts=rollouts, seed=seed,
                                         bound=not rollout_all):
            results.append(result)
            ui.advance("evaluate", f"instance {result.index}")
        ui.finish("evaluate")
    closed_set = {i for a, b in instances if b is not None for i in range(a, b + 1)}
    # The instance that ends an open range (it does not exist) is no row of the table;
    # instances that do not exist are counted in neither total.
    results = [r for r in results if r.error is None or r.index in closed_set]
    existing = [r for r in results if r.error is None]
    if not existing:
        raise UserError(_no_instances_message(generator, instances))
    train = [r for r in existing if r.train]
    unseen = [r for r in existing if not r.train]
    summary = {"train_passed": sum(r.passed for r in train), "train_total": len(train),
               "unseen_passed": sum(r.passed for r in unseen), "unseen_total": len(unseen)}
    summary["out_of_reach"] = sum(r.out_of_reach for r in existing)
    missing = [r.index for r in results if r.error is not None]
    if missing:
        summary["missing"] = missing
    cap = int(generator.settings.get("max_open_instances", 200))
    if any(b is None for _, b in instances) and \
            sum(r.index not in closed_set for r in results) >= cap:
        summary["open_range_capped_at"] = cap
    guards = {u: str(g) for u, g in sorted(generator.guards.items())}
    if as_json:
        doc = {"artifact": str(artifact), "instances": _ranges_text(instances), "guards": guards,
               "threshold": generator.settings["threshold"],
               "rollouts": rollouts or generator.settings["rollouts"],
               "results": [r.to_dict() for r in results], "summary": summary}
        if info:
            doc["training"] = info
        click.echo(json.dumps(doc, indent=2, sort_keys=True))
    else:
        _print_table(results, guards, summary, generator,
                     rollouts or generator.settings["rollouts"],
                     len(results) > SUMMARY_ROWS if summary_form is None else summary_form)
    # An instance asked for by name (a closed range) that does not exist is an error;
    # an open range simply ends there.
    return EXIT_SPEC if missing else EXIT_OK


def _existing_text(generator, below: int) -> str:
    """Which instances exist below ``below``: ``0..7`` (the ones that instantiate)."""
    for last in range(below - 1, max(-1, below - 10_001), -1):
        try:
            generator.instance(last)
        except SpecError:
            continue
        return f"its instances are 0..{last}" if last else "its only instance is 0"
    return "no instance below it exists either"


def _no_instances_message(generator, instances: Ranges) -> str:
    first = instances[0][0]
    try:
        generator.instance(first)
        why = ""
    except SpecError as err:
        why = f" ({err.diagnostics[0].message})" if err.diagnostics else ""
    return (f"{generator.ir.name} has no instance in {_ranges_text(instances)}: instance "
            f"{first} does not exist{why}; {_existing_text(generator, first)}")


def _method_text(generator) -> str:
    """The method an artifact was trained with, as the run's output names it (its
    registry entry's ``note``; an artifact's method is only looked up, never imported)."""
    method = getattr(generator, "method", "genrl")
    layout = getattr(generator, "layout", None)
    note = getattr(methods.REGISTRY.get(method), "note", None)
    if note and "{observation}" in note:
        note = note.format(observation=layout.describe()) if layout is not None else None
    return f"method {method}, {note}" if note else f"method {method}"


#: ``run`` and ``eval`` print a summary instead of the table above this many rows
#: (``--summary``/``--no-summary`` choose).
SUMMARY_ROWS = 30


def _longest_run(ranges: Ranges) -> tuple[int, int] | None:
    """The longest of ``ranges`` (the first of equal ones); None for none."""
    return max(ranges, key=lambda r: r[1] - r[0], default=None)


def _summary_lines(results) -> list[str]:
    """The summary form of the table: counts, the first failure, the longest run of
    passes and the instances that passed and failed, as ranges (``0..57, 59..61``)."""
    existing = [r for r in results if r.error is None]
    passed = _runs(r.index for r in existing if r.passed)
    failed = [r for r in existing if not r.passed]
    n_passed = len(existing) - len(failed)
    train = sum(r.train for r in existing)
    lines = [f"{len(existing)} instance{'s' if len(existing) != 1 else ''} tried ({train} train, "
             f"{len(existing) - train} unseen): {n_passed} passed, {len(failed)} failed"]
    if failed:
        first = min(failed, key=lambda r: r.index)
        lines.append(f"first failure: instance {first.index} "
                     f"({'train' if first.train else 'unseen'}, success {first.success:.3f}"
                     + (", out of reach" if first.out_of_reach else "") + ")")
    else:
        lines.append("first failure: none")
    longest = _longest_run(passed)
    lines.append("longest run of passes: " + (
        f"{_ranges_text((longest,))} ({longest[1] - longest[0] + 1} "
        f"instance{'s' if longest[1] != longest[0] else ''})" if longest else "none"))
    lines.append(f"passed: {_ranges_text(passed) if passed else 'none'}")
    lines.append(f"failed: {_ranges_text(_runs(r.index for r in failed)) if failed else 'none'}")
    for label, path in _group_paths({r.index: tuple(r.path) for r in existing}):
        lines.append(f"path {' -> '.join(path)}: {label}")
    return lines


def _print_table(results, guards, summary, generator, rollouts: int,
                 summary_form: bool = False) -> None:
    from rich.console import Console

    console = Console(file=sys.stdout, highlight=False)
    for u, text in guards.items():
        console.print(f"guard at {u}: {text}")
    # The title on a line of its own: as a table title rich wraps it to the table's width.
    console.print(f"{generator.ir.name} ({_method_text(generator)}): success over {rollouts} rollouts of "
                  f"{generator.settings['test_horizon']} steps (pass iff > "
                  f"{generator.settings['threshold']})", soft_wrap=True)
    if summary_form:
        for line in _summary_lines(results):
            console.print(line, soft_wrap=True)
        console.print("(a summary of the table; --no-summary prints one row per instance)",
                      soft_wrap=True)
    else:
        _print_rows(console, results)
    _print_totals(console, summary, generator)


def _print_rows(console, results) -> None:
    from rich.table import Table

    table = Table()
    for column, justify in (("instance", "right"), ("kind", "left"), ("path", "left"),
                            ("success", "right"), ("result", "left")):
        table.add_column(column, justify=justify)
    for r in results:
        if r.error is not None:
            table.add_row(str(r.index), "train" if r.train else "unseen", "-", "-",
                          f"[yellow]no such instance[/]: {r.error}")
            continue
        table.add_row(str(r.index), "train" if r.train else "unseen", " -> ".join(r.path),
                      f"{r.success:.3f}" + ("*" if r.out_of_reach else ""),
                      "[green]pass[/]" if r.passed else "[red]fail[/]")
    console.print(table)


def _print_totals(console, summary, generator) -> None:
    console.print(f"successful train {summary['train_passed']}/{summary['train_total']}, "
                  f"unseen {summary['unseen_passed']}"
                  + (f" (of {summary['unseen_total']} tried)" if summary["unseen_total"] else "")
                  + (f"; no such instance: {_ranges_text(_runs(summary['missing']))}"
                     if summary.get("missing") else "")
                  + (f"; the open range stopped at max_open_instances = "
                     f"{summary['open_range_capped_at']}: at least that many"
                     if "open_range_capped_at" in summary else ""))
    if summary["out_of_reach"]:
        console.print(f"* {summary['out_of_reach']} instance(s) out of reach: no start state can "
                      f"reach a target of the path in {generator.settings['test_horizon']} steps, "
                      f"so no rollout can succeed (not rolled out; --rollout-all rolls them out)")


# --------------------------------------------------------------------------- commands


_seed = click.option("--seed", type=click.IntRange(min=0, max=LEARN_SETTINGS["seed"].maximum),
                     default=None,
                     help="Seed of every random choice (default: the spec's learn seed, 0).")
_set = click.option("--set", "overrides", multiple=True, callback=set_option, metavar="KEY=VALUE",
                    help="Override a learn setting, e.g. --set iterations=50 (repeatable).")
_quiet = click.option("-q", "--quiet", is_flag=True, help="No progress bars or notes on stderr.")
_json = click.option("--json", "as_json", is_flag=True,
                     help="Print machine-readable results (JSON) on stdout.")
_instances = click.option("--instances", callback=_instances_option, default=None,
                          metavar="RANGES", help="Instances to evaluate: 0..7, 0,2,4..6 or 8.. "
                          "(open: until max_failures consecutive failures). Default: the "
                          "spec's train and test instances.")
_rollouts = click.option("--rollouts",
                         type=click.IntRange(min=1, max=LEARN_SETTINGS["rollouts"].maximum),
                         default=None,
                         help="Rollouts per success estimate (default: the learn setting, 1000).")
_rollout_all = click.option("--rollout-all", is_flag=True,
                            help="Roll out every instance, also those no start state can reach "
                            "within the horizon (by default decided without rollouts: success "
                            "0, marked *; the same results, slower).")
_jobs = click.option("--jobs", type=click.IntRange(min=1, max=256), default=None, metavar="N",
                     help="Worker processes that train independent edges at once (the edges "
                     "out of the vertices of one level of the graph; default: one per usable "
                     "CPU, or $SPECTRL_TRAIN_WORKERS). The artifact is the same for any N.")
_output = click.option("-o", "--output", type=click.Path(path_type=str),
                       callback=artifact_output_file, default=None,
                       help="Artifact path (default: build/STEM.genrl; build/STEM.METHOD.genrl "
                       "for a method other than the default). An existing file that is not an "
                       "artifact of this spec, method and settings is an error before any "
                       "training (--force overwrites it).")
_force = click.option("--force", is_flag=True,
                      help="Overwrite the -o file even if it holds another spec's or other "
                      "settings' artifact, or is no artifact at all.")
_summary = click.option("--summary/--no-summary", "summary", default=None,
                        help="A summary of the results (counts, first failure, longest run of "
                        "passes, the instances that passed and failed as ranges) instead of "
                        "one row per instance; --no-summary prints every row. Default: the "
                        f"summary when the table would have more than {SUMMARY_ROWS} rows.")
_resume = click.option("--resume", is_flag=True,
                       help="Continue an interrupted training from its checkpoint.")
_log_dir = click.option("--log-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
                        metavar="DIR", help="Write the training curves to DIR: per edge and ARS "
                        "iteration the reward, best reward, step size and wall time "
                        "(iterations.csv), each edge's measured success (success.csv), and "
                        "TensorBoard event files when tensorboard is installed.")
_method = click.option("--method", type=click.Choice(list(methods.METHODS)),
                       default=DEFAULT_METHOD, show_default=True,
                       help=methods.help_text() + " The artifact of a method other than the "
                            "default goes to build/STEM.METHOD.genrl.")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spectrl")
@traceback_option
def cli() -> None:
    """Train policy generators for inductive tasks (GenRL) and evaluate them."""


_spec_arg = click.argument("spec_file", metavar="FILE", type=click.Path(path_type=Path))


@cli.command("run")
@_spec_arg
@_instances
@_output
@_force
@click.option("--retrain", is_flag=True, help="Train even if a matching artifact exists.")
@_method
@_resume
@_seed
@_set
@_rollouts
@_rollout_all
@_jobs
@_log_dir
@_summary
@_json
@_quiet
@traceback_option
def run_command(spec_file, instances, output, force, retrain, method, resume, seed, overrides,
                rollouts, rollout_all, jobs, log_dir, summary, as_json, quiet) -> int:
    """Train FILE (or reuse its matching artifact), then evaluate the instances."""
    artifact, info = _train(spec_file, output, seed, overrides, retrain, resume, quiet, as_json,
                            reuse=True, method=method, log_dir=log_dir, show_guards=False,
                            jobs=jobs, force=force)
    return _evaluate(artifact, instances, rollouts, None if seed is None else seed, quiet,
                     as_json, info, rollout_all=rollout_all, summary_form=summary)


@cli.command("train")
@_spec_arg
@_output
@_force
@_method
@_resume
@_seed
@_set
@_jobs
@_log_dir
@_json
@_quiet
@traceback_option
def train_command(spec_file, output, force, method, resume, seed, overrides, jobs, log_dir,
                  as_json, quiet) -> int:
    """Train FILE's policy generator and write its artifact."""
    artifact, info = _train(spec_file, output, seed, overrides, True, resume, quiet, as_json,
                            reuse=False, method=method, log_dir=log_dir, jobs=jobs, force=force)
    if as_json:
        click.echo(json.dumps({"artifact": str(artifact), **info}, indent=2, sort_keys=True))
    return EXIT_OK


@cli.command("eval")
@click.argument("artifact", type=click.Path(path_type=Path))
@_instances
@_rollouts
@_rollout_all
@_seed
@_summary
@_json
@_quiet
@traceback_option
def eval_command(artifact, instances, rollouts, rollout_all, seed, summary, as_json,
                 quiet) -> int:
    """Evaluate the policy generator ARTIFACT on instances."""
    return _evaluate(artifact, instances, rollouts, seed, quiet, as_json,
                     rollout_all=rollout_all, summary_form=summary)


def _render_instances_option(ctx, param, value):
    ranges = _instances_option(ctx, param, value)
    if ranges is not None and any(stop is None for _, stop in ranges):
        raise click.BadParameter("render needs closed ranges (e.g. 0..9), not an open one",
                                 ctx=ctx, param=param)
    return ranges


def _render_groups(per_instance: dict[int, tuple[str, ...]], train: set[int]):
    """The legend's groups: per path, its training instances and its unseen ones apart
    (``training instances 0..4``, ``unseen instances 6..9``), each with its colour: blues
    for training, reds for unseen, as ``spectrl plot`` draws them."""
    from ..render import TRAIN_COLORS, UNSEEN_COLORS

    groups, colors, used = [], [], {True: 0, False: 0}
    for is_train in (True, False):
        part = {i: p for i, p in per_instance.items() if (i in train) == is_train}
        for label, path in _group_paths(part):
            shades = TRAIN_COLORS if is_train else UNSEEN_COLORS
            colors.append(shades[used[is_train] % len(shades)])
            used[is_train] += 1
            groups.append((f"{'training' if is_train else 'unseen'} {label}", path))
    return groups, tuple(colors)


@cli.command("render")
@click.argument("artifact", type=click.Path(path_type=Path))
@click.option("-o", "--output-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("build"), show_default=True,
              help="Directory for the drawings, named STEM.learned.{dot,svg,png} (so that "
                   "they never replace spectrlc compile's STEM.{dot,svg,png}).")
@click.option("--instances", callback=_render_instances_option, default=None, metavar="RANGES",
              help="Instances whose paths to draw: 3, 0..7 or 0,2,4..6 (closed ranges). "
                   "Default: the training instances.")
@_json
@_quiet
@traceback_option
def render_command(artifact, output_dir, instances, as_json, quiet) -> int:
    """Draw the abstract graph of ARTIFACT with its learned guards and each instance's path."""
    from ..generator.generator import load_generator
    from ..render import Overlay, to_pydot, write_outputs

    generator = load_generator(artifact)
    if instances is None:
        instances = tuple((i, i) for i in generator.train_instances)
    chosen = sorted({i for a, b in instances for i in range(a, b + 1)})
    per_instance: dict[int, tuple[str, ...]] = {}
    for i in chosen:
        try:
            per_instance[i] = tuple(generator.path(i))
        except Exception as err:  # noqa: BLE001 - an instance outside the rules' range
            if isinstance(err, SpecError):
                raise UserError(f"instance {i}: {err.diagnostics[0].message}") from None
            raise
    paths, colors = _render_groups(per_instance, set(generator.train_instances))
    guards = tuple((u, str(g)) for u, g in sorted(generator.guards.items()))
    what = "learned guards and paths" if guards else "paths (no branching vertex: no guards)"
    overlay = Overlay(guards=guards, paths=tuple(paths), path_colors=colors,
                      title=f"{generator.ir.name}: {what}")
    dot = to_pydot(generator.ir, overlay=overlay)
    written, note = write_outputs(dot, output_dir, f"{artifact.stem}.learned",
                                  ("dot", "svg", "png"))
    if as_json:
        click.echo(json.dumps({"written": [str(p) for p in written], "note": note,
                               "guards": dict(guards),
                               "paths": {label: list(p) for label, p in paths},
                               "instances": {str(i): list(p) for i, p in per_instance.items()}},
                              indent=2))
    else:
        for p in written:
            click.echo(f"wrote {p}")
        if note and not quiet:
            click.echo(f"note: {note}", err=True)
    return EXIT_OK


cli.add_command(bench_command)
cli.add_command(export_command)
cli.add_command(plot_command)


def _artifact_errors() -> tuple[type[BaseException], ...]:
    # Only an imported artifact module can have raised its error: --help and --version
    # never import it (nor torch).
    module = sys.modules.get("spectrl_dsl.generator.artifact")
    return (module.ArtifactError,) if module is not None else ()


def main(argv: list[str] | None = None) -> None:
    main_shell(lambda: run(cli, argv, prog_name="spectrl", user_errors=_artifact_errors))


if __name__ == "__main__":
    main()
