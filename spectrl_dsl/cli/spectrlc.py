"""``spectrlc``: the compiler's command line (check, fmt, compile, explain).

A thin shell over the library: ``pipeline.check_source``,
``syntax.format.format_source`` and the compile command of
``cli/compile_cmd.py``.  Exit codes: 0 ok, 1 spec errors, 2 usage errors,
70 internal error (see ``cli/common.py``).

``compile`` is the one command whose module is loaded when it is asked for (run, or
listed by ``--help``; ``_Commands``): it imports the renderer and Graphviz's pydot,
which ``check``, ``fmt`` and ``explain`` do not need.
"""

from __future__ import annotations

import difflib
import importlib
import json
from pathlib import Path

import click

from .. import __version__
from ..diagnostics import SpecError, diagnostic_json
from ..explain import catalogued_codes, explain
from ..pipeline import check_source, decode_source, read_source
from ..syntax.format import format_source
from .common import (EXIT_OK, EXIT_SPEC, main_shell, report_spec_error, run, traceback_option,
                     write_text_atomic)


class _Commands(click.Group):
    """spectrlc's commands: those defined here, and those of ``LAZY`` (name -> module and
    attribute), imported from their module when the command is run or listed."""

    LAZY = {"compile": ("spectrl_dsl.cli.compile_cmd", "compile_command")}

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.LAZY})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.LAZY and name not in self.commands:
            module, attr = self.LAZY[name]
            self.add_command(getattr(importlib.import_module(module), attr), name)
        return super().get_command(ctx, name)


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spectrlc")
@traceback_option
def cli() -> None:
    """Check, format and compile .spec files (inductive RL tasks in SPECTRL)."""


#: The name of standard input in diagnostics (``spectrlc check -``).
STDIN_NAME = "<stdin>"


def _read_check_input(path: Path) -> tuple[str, str]:
    """``(source, name)`` of a FILE argument; ``-`` is standard input, named ``<stdin>``."""
    if str(path) == "-":
        stream = click.get_binary_stream("stdin")
        return decode_source(stream.read(), STDIN_NAME), STDIN_NAME
    return read_source(path), str(path)


@cli.command("check")
@click.argument("files", nargs=-1, required=True,
                type=click.Path(dir_okay=True, allow_dash=True, path_type=Path))
@click.option("-q", "--quiet", is_flag=True, help="Print nothing for files without errors.")
@click.option("--format", "output_format", type=click.Choice(["text", "json"]), default="text",
              show_default=True, help="json: one JSON object per diagnostic and line on "
              "stdout (file, range, code, severity, message, help, notes), for editors and CI.")
@traceback_option
def check_command(files: tuple[Path, ...], quiet: bool, output_format: str) -> int:
    """Parse and check FILES (- reads standard input); print every error found, sorted by
    position.  Runs every static check of compile and of run before training."""
    if sum(str(f) == "-" for f in files) > 1:
        raise click.UsageError("standard input (-) can be checked only once")
    failed = 0
    for path in files:
        name = STDIN_NAME if str(path) == "-" else str(path)
        try:
            source, name = _read_check_input(path)
            check_source(source, name)
        except SpecError as err:
            if output_format == "json":
                for d in err.diagnostics:
                    click.echo(json.dumps(diagnostic_json(d, err.filename or name),
                                          sort_keys=True))
            else:
                report_spec_error(err)
            failed += 1
            continue
        if not quiet and output_format == "text":
            click.echo(f"{name}: ok")
    if failed and len(files) > 1 and output_format == "text":
        click.echo(f"{failed} of {len(files)} files have errors", err=True)
    return EXIT_SPEC if failed else EXIT_OK


@cli.command("explain")
@click.argument("code")
@traceback_option
def explain_command(code: str) -> int:
    """Print the entry of CODE (e.g. E103) in the diagnostics catalogue, docs/diagnostics.md."""
    text = explain(code)
    if text is None:
        near = [c for c in catalogued_codes() if c[:2] == code.strip().upper()[:2]]
        hint = (f"; codes of the {near[0][:2]}xx range: {', '.join(near)}" if near else
                "; codes look like E103 (docs/diagnostics.md lists them all)")
        click.echo(f"error: no diagnostic code {code.strip()!r} in the catalogue{hint}",
                   err=True)
        return EXIT_SPEC
    click.echo(text, nl=False)
    return EXIT_OK


@cli.command("fmt")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=True, path_type=Path))
@click.option("--check", "check_only", is_flag=True,
              help="Do not write; exit 1 and show a diff if a file is not formatted.")
@click.option("--stdout", "to_stdout", is_flag=True, help="Print the formatted text instead "
              "of rewriting the file.")
@traceback_option
def fmt_command(files: tuple[Path, ...], check_only: bool, to_stdout: bool) -> int:
    """Format FILES in the canonical style (rewrites them in place)."""
    status = EXIT_OK
    for path in files:
        try:
            source = read_source(path)
            formatted = format_source(source, str(path))
        except SpecError as err:
            report_spec_error(err)
            status = EXIT_SPEC
            continue
        if to_stdout:
            click.echo(formatted, nl=False)
        elif check_only:
            if formatted != source:
                diff = difflib.unified_diff(source.splitlines(keepends=True),
                                            formatted.splitlines(keepends=True),
                                            f"{path}", f"{path} (formatted)")
                click.echo("".join(diff), nl=False)
                click.echo(f"{path}: would be reformatted", err=True)
                status = EXIT_SPEC
        elif formatted != source:
            write_text_atomic(path, formatted)
            click.echo(f"{path}: reformatted", err=True)
    return status


def main(argv: list[str] | None = None) -> None:
    main_shell(lambda: run(cli, argv, prog_name="spectrlc"))


if __name__ == "__main__":
    main()
