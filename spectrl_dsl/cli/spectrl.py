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
import re
import sys
from pathlib import Path

import click

from .. import __version__
from .. import api as _api
from ..catalog import LEARN_SETTINGS, MAX_INSTANCE_INDEX
from .common import (EXIT_OK, EXIT_SPEC, UserError, check_output_path, interrupted_exit,
                     main_shell, run, set_option, traceback_option)

__all__ = ["cli", "main", "parse_instances", "Ranges"]

Ranges = tuple[tuple[int, "int | None"], ...]

_ITEM = re.compile(r"^\s*(\d+)\s*(?:(\.\.)\s*(\d+)?)?\s*$")


def parse_instances(text: str) -> Ranges:
    """``"0..7"``, ``"0,2,4..6"``, ``"8.."`` -> inclusive ``(start, stop)`` ranges (``None``: open).

    Indices lie in ``0..MAX_INSTANCE_INDEX``. Raises ``ValueError`` with a
    message fit for the user.
    """
    if not text or not text.strip():
        raise ValueError("no instances given; write e.g. 0..7, 0,2,4..6 or 8..")
    ranges = []
    for item in text.split(","):
        match = _ITEM.match(item)
        if not match:
            stripped = item.strip()
            if stripped.startswith("-") or re.match(r"^-?\d+\s*\.\.\s*-", stripped):
                raise ValueError(f"{stripped!r}: instance indices are integers >= 0")
            raise ValueError(f"{stripped!r} is not an instance or a range "
                             "(write e.g. 3, 0..7 or 8..)")
        for digits in (match.group(1), match.group(3)):
            if digits is not None and (len(digits) > 12 or int(digits) > MAX_INSTANCE_INDEX):
                raise ValueError(f"instance {digits[:20]}{'...' if len(digits) > 20 else ''} is "
                                 f"out of range: instance indices are at most {MAX_INSTANCE_INDEX}")
        start = int(match.group(1))
        if match.group(2) is None:
            ranges.append((start, start))
        elif match.group(3) is None:
            ranges.append((start, None))
        else:
            stop = int(match.group(3))
            if stop < start:
                raise ValueError(f"{item.strip()!r} is empty: the range ends before it starts "
                                 f"(ranges are inclusive: {stop}..{start}?)")
            ranges.append((start, stop))
    return tuple(ranges)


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


def _ranges_text(ranges: Ranges) -> str:
    return ", ".join(f"{a}" if a == b else f"{a}.." if b is None else f"{a}..{b}" for a, b in ranges)


# --------------------------------------------------------------------------- progress


class ProgressUI:
    """Rich progress bars on stderr for the library's progress events (or nothing)."""

    _NAMES = {"base": "base policy", "kappa": "kappa", "measure": "edge success",
              "guards": "guards", "evaluate": "evaluate"}

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.progress = None
        self.tasks: dict[tuple[str, str], int] = {}

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn)

            self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                     MofNCompleteColumn(), TimeElapsedColumn(),
                                     TextColumn("{task.fields[note]}"),
                                     console=Console(stderr=True), transient=False)
            self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
        return False

    def __call__(self, event) -> None:
        if self.progress is None or event.phase == "edge":
            return
        key = (event.phase, event.label)
        name = f"{self._NAMES.get(event.phase, event.phase)} {event.label}".strip()
        if event.kind == "start":
            self.tasks[key] = self.progress.add_task(name, total=event.total, note="")
        elif key in self.tasks:
            task = self.tasks[key]
            if event.kind == "advance":
                note = ""
                if "reward" in event.info:
                    note = f"reward {event.info['reward']:.3f}"
                self.progress.update(task, advance=1, note=note)
            elif event.kind == "end":
                total = self.progress.tasks[task].total
                self.progress.update(task, completed=total)


def _progress_enabled(quiet: bool, as_json: bool) -> bool:
    return not quiet and sys.stderr.isatty()


# --------------------------------------------------------------------------- shared steps


#: The default method of ``spectrl run``/``train`` (``api.DEFAULT_METHOD``).
DEFAULT_METHOD = _api.DEFAULT_METHOD
_default_artifact = _api.default_artifact


def _train(spec_file: Path, output: Path | None, seed, overrides, retrain: bool, resume: bool,
           quiet: bool, as_json: bool, reuse: bool, method: str = DEFAULT_METHOD,
           log_dir: Path | None = None) -> tuple[Path, dict]:
    """``api.train_artifact`` with progress bars, notes on stderr and CLI errors."""
    from ..learn.genrl import SettingError, TrainingError, TrainingInterrupted
    from ..pipeline import compile_file

    genrl_like = method in ("genrl", "genrl-ir")
    if resume and not genrl_like:
        raise click.UsageError(f"--resume continues a GenRL training; the baseline {method} "
                               f"keeps no checkpoint (train it again without --resume)")
    ir = compile_file(spec_file)
    try:
        _api.train_settings(ir, method, overrides, seed)
    except SettingError as err:
        raise click.UsageError(str(err)) from None
    path = _default_artifact(spec_file, method) if output is None else output
    say = (lambda *a: None) if quiet or as_json else (lambda m: click.echo(m, err=True))
    if log_dir is not None:
        # Before any training, like the output: a log that cannot be written must not cost the run.
        check_output_path(Path(log_dir) / "iterations.csv")
    try:
        with ProgressUI(_progress_enabled(quiet, as_json)) as ui:
            # Before any training (before_training, then the environment probe): an output
            # that cannot be written, or an environment whose states overflow, must not
            # cost the run.
            outcome = _api.train_artifact(
                ir, path, method=method, settings=overrides, seed=seed, progress=ui,
                resume=resume, reuse=reuse and not retrain, log_dir=log_dir,
                before_training=lambda: check_output_path(path, ".ckpt"))
    except _api.EnvironmentProblem as err:
        raise UserError(str(err)) from None
    except TrainingInterrupted as stop:
        ckpt = getattr(stop, "checkpoint", None)
        if ckpt is None:
            click.echo(f"interrupted after {len(stop.completed)} finished edge(s); no checkpoint "
                       f"(a baseline is trained again)", err=True)
        else:
            click.echo(f"interrupted after {len(stop.completed)} finished edge(s); checkpoint "
                       f"saved to {ckpt}; continue with --resume", err=True)
        raise click.exceptions.Exit(interrupted_exit()) from None
    except TrainingError as err:
        raise UserError(f"training failed: {err}") from None
    if not outcome.trained:
        say(f"reusing {path} (same spec, method, settings and seed; --retrain to train again)"
            + (f"; nothing trained, so no curves in {log_dir}" if log_dir is not None else ""))
        return path, {"trained": False, "seconds": 0.0, "method": method}
    training, written, seconds = outcome.training, outcome.artifact, outcome.seconds
    if log_dir is not None:
        say(f"training curves in {log_dir}")
    say(f"trained {spec_file} in {seconds:.1f} s -> {written}")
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
              as_json: bool, info: dict | None = None) -> int:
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
    with ProgressUI(_progress_enabled(quiet, as_json)) as ui:
        if ui.progress is not None:
            task = ui.progress.add_task("evaluate", total=None, note="")
        for result in evaluate_instances(generator, instances, rollouts=rollouts, seed=seed):
            results.append(result)
            if ui.progress is not None:
                ui.progress.update(task, advance=1, note=f"instance {result.index}")
    train = [r for r in results if r.train]
    unseen = [r for r in results if not r.train]
    summary = {"train_passed": sum(r.passed for r in train), "train_total": len(train),
               "unseen_passed": sum(r.passed for r in unseen), "unseen_total": len(unseen)}
    cap = int(generator.settings.get("max_open_instances", 200))
    closed_set = {i for a, b in instances if b is not None for i in range(a, b + 1)}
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
                     rollouts or generator.settings["rollouts"])
    # An instance asked for by name (a closed range) that does not exist is an error;
    # an open range simply ends there.
    closed = {i for a, b in instances if b is not None for i in range(a, b + 1)}
    missing = [r for r in results if r.error is not None and r.index in closed]
    return EXIT_SPEC if missing else EXIT_OK


def _method_text(generator) -> str:
    """The method an artifact was trained with, as the run's output names it."""
    method = getattr(generator, "method", "genrl")
    layout = getattr(generator, "layout", None)
    if method == "genrl-ir" and layout is not None:
        return f"method genrl-ir, policies observe {layout.describe()}"
    if method == "genrl":
        return "method genrl, the paper's kappa-polynomials"
    return f"method {method}"


def _print_table(results, guards, summary, generator, rollouts: int) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(file=sys.stdout, highlight=False)
    for u, text in guards.items():
        console.print(f"guard at {u}: {text}")
    # The title on a line of its own: as a table title rich wraps it to the table's width.
    console.print(f"{generator.ir.name} ({_method_text(generator)}): success over {rollouts} rollouts of "
                  f"{generator.settings['test_horizon']} steps (pass iff > "
                  f"{generator.settings['threshold']})", soft_wrap=True)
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
                      f"{r.success:.3f}", "[green]pass[/]" if r.passed else "[red]fail[/]")
    console.print(table)
    console.print(f"successful train {summary['train_passed']}/{summary['train_total']}, "
                  f"unseen {summary['unseen_passed']}"
                  + (f" (of {summary['unseen_total']} tried)" if summary["unseen_total"] else "")
                  + (f"; the open range stopped at max_open_instances = "
                     f"{summary['open_range_capped_at']}: at least that many"
                     if "open_range_capped_at" in summary else ""))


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
_output = click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
                       default=None, help="Artifact path (default: build/STEM.genrl; "
                       "build/STEM.METHOD.genrl for a method other than the default).")
_resume = click.option("--resume", is_flag=True,
                       help="Continue an interrupted training from its checkpoint.")
_log_dir = click.option("--log-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
                        metavar="DIR", help="Write the training curves to DIR: per edge and ARS "
                        "iteration the reward, best reward, step size and wall time "
                        "(iterations.csv), each edge's measured success (success.csv), and "
                        "TensorBoard event files when tensorboard is installed.")
_method = click.option("--method", type=click.Choice(["genrl-ir", "genrl", "base1", "base2", "base3"]),
                       default=DEFAULT_METHOD, show_default=True,
                       help="genrl-ir: edge policies that observe each instance's own "
                            "predicates (goal and obstacle vectors from the IR); genrl: the "
                            "paper's GenRL (kappa-polynomials); "
                            "or a baseline of the paper: one policy per edge for all "
                            "instances, updated per instance in turn (base1), on the softmin "
                            "over instances (base2), or base2 with the index as an input (base3). "
                            "The artifact of a method other than the default goes to "
                            "build/STEM.METHOD.genrl.")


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
@click.option("--retrain", is_flag=True, help="Train even if a matching artifact exists.")
@_method
@_resume
@_seed
@_set
@_rollouts
@_log_dir
@_json
@_quiet
@traceback_option
def run_command(spec_file, instances, output, retrain, method, resume, seed, overrides, rollouts,
                log_dir, as_json, quiet) -> int:
    """Train FILE (or reuse its matching artifact), then evaluate the instances."""
    artifact, info = _train(spec_file, output, seed, overrides, retrain, resume, quiet, as_json,
                            reuse=True, method=method, log_dir=log_dir)
    return _evaluate(artifact, instances, rollouts, None if seed is None else seed, quiet,
                     as_json, info)


@cli.command("train")
@_spec_arg
@_output
@_method
@_resume
@_seed
@_set
@_log_dir
@_json
@_quiet
@traceback_option
def train_command(spec_file, output, method, resume, seed, overrides, log_dir, as_json,
                  quiet) -> int:
    """Train FILE's policy generator and write its artifact."""
    artifact, info = _train(spec_file, output, seed, overrides, True, resume, quiet, as_json,
                            reuse=False, method=method, log_dir=log_dir)
    if as_json:
        click.echo(json.dumps({"artifact": str(artifact), **info}, indent=2, sort_keys=True))
    return EXIT_OK


@cli.command("eval")
@click.argument("artifact", type=click.Path(path_type=Path))
@_instances
@_rollouts
@_seed
@_json
@_quiet
@traceback_option
def eval_command(artifact, instances, rollouts, seed, as_json, quiet) -> int:
    """Evaluate the policy generator ARTIFACT on instances."""
    return _evaluate(artifact, instances, rollouts, seed, quiet, as_json)


@cli.command("render")
@click.argument("artifact", type=click.Path(path_type=Path))
@click.option("-o", "--output-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("build"), show_default=True, help="Directory for the drawings.")
@_instances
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
    if any(stop is None for _, stop in instances):
        raise click.BadParameter("render needs closed ranges (e.g. 0..9), not an open one",
                                 param_hint="--instances")
    chosen = sorted({i for a, b in instances for i in range(a, b + 1)})
    per_instance: dict[int, tuple[str, ...]] = {}
    for i in chosen:
        try:
            per_instance[i] = tuple(generator.path(i))
        except Exception as err:  # noqa: BLE001 - an instance outside the rules' range
            from ..diagnostics import SpecError

            if isinstance(err, SpecError):
                raise UserError(f"instance {i}: {err.diagnostics[0].message}") from None
            raise
    paths = _group_paths(per_instance)
    guards = tuple((u, str(g)) for u, g in sorted(generator.guards.items()))
    overlay = Overlay(guards=guards, paths=tuple(paths),
                      title=f"{generator.ir.name}: learned guards and paths")
    dot = to_pydot(generator.ir, overlay=overlay)
    written, note = write_outputs(dot, output_dir, artifact.stem, ("dot", "svg", "png"))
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


def _register_suite_commands() -> None:
    from .bench_cmd import bench_command
    from .export_cmd import export_command
    from .plot_cmd import plot_command

    cli.add_command(bench_command)
    cli.add_command(export_command)
    cli.add_command(plot_command)


_register_suite_commands()


def main(argv: list[str] | None = None) -> None:
    def body() -> int:
        from .. import interrupts

        with interrupts.deferred():  # torch's import must not be cut (see cli/entry.py)
            from ..generator.artifact import ArtifactError
        if interrupts.received() is not None:
            raise KeyboardInterrupt
        return run(cli, argv, prog_name="spectrl", user_errors=(ArtifactError,))

    main_shell(body)


if __name__ == "__main__":
    main()
