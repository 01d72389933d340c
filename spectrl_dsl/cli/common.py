"""The shell every command runs in: errors become messages and exit codes.

Exit codes (as in docs/cli.md):

* 0  success
* 1  the spec (or an artifact, or a file) is wrong: diagnostics on stderr
* 2  usage error: a wrong flag or argument (click's own message)
* 70 internal error: a bug in spectrl_dsl; the message says how to see the
  traceback (``--traceback`` or ``SPECTRL_TRACEBACK=1``)
* 130 interrupted (Ctrl-C)
"""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Callable, Sequence

import click

from .. import __version__
from ..diagnostics import MAX_ERRORS, SpecError

EXIT_OK = 0
EXIT_SPEC = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130


class UserError(Exception):
    """A problem the user can fix that is not a spec diagnostic (e.g. a bad artifact).

    ``str(err)`` is the whole message; the CLI prints ``error: <message>`` and exits 1.
    """


def _want_traceback(argv: Sequence[str]) -> bool:
    return "--traceback" in argv or os.environ.get("SPECTRL_TRACEBACK", "") not in ("", "0")


def _color(stream) -> bool:
    if os.environ.get("NO_COLOR"):
        return False
    return hasattr(stream, "isatty") and stream.isatty()


def _max_errors() -> int | None:
    """How many diagnostics to print: ``SPECTRL_MAX_ERRORS`` (a count, or ``all`` / 0 for
    every one); 50 when unset or not a count."""
    text = os.environ.get("SPECTRL_MAX_ERRORS", "").strip().lower()
    if text in ("all", "0"):
        return None
    return int(text) if text.isdigit() else MAX_ERRORS


def report_spec_error(err: SpecError) -> None:
    click.echo(err.render(color=_color(sys.stderr), max_errors=_max_errors()), err=True)


def run(command: click.Command, argv: Sequence[str] | None = None, prog_name: str | None = None,
        user_errors: tuple[type[BaseException], ...] = ()) -> int:
    """Run a click command and map every outcome to an exit code (never a traceback)."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        result = command.main(args=args, prog_name=prog_name, standalone_mode=False)
    except click.exceptions.Exit as err:  # pragma: no cover - click returns these itself
        return err.exit_code
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        return EXIT_INTERRUPTED
    except SpecError as err:
        report_spec_error(err)
        return EXIT_SPEC
    except (UserError, *user_errors) as err:
        click.echo(f"error: {err}", err=True)
        return EXIT_SPEC
    except KeyboardInterrupt:
        click.echo("Interrupted.", err=True)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `spectrlc compile ... | head`
        return EXIT_OK
    except Exception as err:  # noqa: BLE001 - the one place that turns bugs into a message
        if _want_traceback(args):
            traceback.print_exc()
        click.echo(
            f"internal error: {type(err).__name__}: {err}\n"
            f"This is a bug in spectrl_dsl {__version__} (Python {sys.version.split()[0]}), "
            "not in your spec.\nRerun with --traceback (or SPECTRL_TRACEBACK=1) to see where "
            "it happened, and report it with the spec that triggers it.", err=True)
        return EXIT_INTERNAL
    if isinstance(result, int):
        return result
    return EXIT_OK


def traceback_option(f: Callable) -> Callable:
    """``--traceback``: accepted by every group; read by :func:`run` from argv."""
    return click.option("--traceback", is_flag=True, expose_value=False, is_eager=True,
                        help="On an internal error, print the Python traceback.")(f)


def set_option(ctx, param, values) -> dict:
    """Callback of ``--set KEY=VALUE`` (repeatable): learn-setting overrides, checked like
    the spec's own ``learn { }`` settings; a bad one is a usage error (exit 2)."""
    from ..learn.genrl import SettingError, parse_override

    out = {}
    for text in values:
        try:
            key, value = parse_override(text)
        except SettingError as err:
            raise click.BadParameter(str(err), ctx=ctx, param=param) from None
        out[key] = value
    return out


def write_text_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` so that a crash never leaves half a file."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        try:
            mode = path.stat().st_mode & 0o7777
        except FileNotFoundError:  # a new file: what open() would have given it
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
