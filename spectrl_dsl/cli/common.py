"""The shell every command runs in: errors become messages and exit codes.

Exit codes (as in docs/cli.md):

* 0  success
* 1  the spec (or an artifact, or a file) is wrong: diagnostics on stderr
* 2  usage error: a wrong flag or argument (click's own message)
* 70 internal error: a bug in spectrl_dsl; the message says how to see the
  traceback (``--traceback`` or ``SPECTRL_TRACEBACK=1``)
* 130 interrupted (Ctrl-C, SIGINT), 143 terminated (SIGTERM): training saves a
  checkpoint first (``spectrl_dsl.interrupts``)

:func:`main_shell` is what the entry points run: it installs the signal
handlers before anything heavy is imported and never lets a traceback out.
"""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
import warnings
from pathlib import Path
from typing import Callable, Sequence

import click

from .. import __version__, interrupts
from ..diagnostics import MAX_ERRORS, SpecError
from ..learn.settings import SettingError, parse_override

EXIT_OK = 0
EXIT_SPEC = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


def interrupted_exit() -> int:
    """The exit status of an interrupted command: 128 + the first signal (130 by default)."""
    return interrupts.exit_code(EXIT_INTERRUPTED)


def _interrupt_message() -> str:
    return "terminated (SIGTERM)." if interrupted_exit() == EXIT_TERMINATED else "Interrupted."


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
        user_errors: tuple[type[BaseException], ...]
        | Callable[[], tuple[type[BaseException], ...]] = ()) -> int:
    """Run a click command and map every outcome to an exit code (never a traceback).

    ``user_errors``: more exception types reported like :class:`UserError` (exit 1), or
    a function that returns them once one is raised (so that their modules, e.g. the
    artifact's with torch, need not be imported for a command that never raises them).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not callable(user_errors):
        user_errors = (lambda fixed: lambda: fixed)(tuple(user_errors))
    try:
        result = command.main(args=args, prog_name=prog_name, standalone_mode=False)
    except click.exceptions.Exit as err:  # pragma: no cover - click returns these itself
        return err.exit_code
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except click.exceptions.Abort:  # click's form of KeyboardInterrupt (and of EOF at a prompt)
        click.echo(_interrupt_message(), err=True)
        return interrupted_exit()
    except SpecError as err:
        report_spec_error(err)
        return EXIT_SPEC
    except UserError as err:
        click.echo(f"error: {err}", err=True)
        return EXIT_SPEC
    except KeyboardInterrupt:
        click.echo(_interrupt_message(), err=True)
        return interrupted_exit()
    except BrokenPipeError:  # e.g. `spectrlc compile ... | head`
        return EXIT_OK
    except MemoryError:
        click.echo("error: out of memory (the input asks for more than this machine has; "
                   "use fewer instances, rollouts or a shorter horizon)", err=True)
        return EXIT_SPEC
    except OSError as err:  # the file system said no: a user-side problem, with its file
        where = f"{err.filename}: " if getattr(err, "filename", None) else ""
        click.echo(f"error: {where}{err.strerror or err}", err=True)
        return EXIT_SPEC
    except Exception as err:  # noqa: BLE001 - the one place that turns bugs into a message
        if isinstance(err, user_errors()):
            click.echo(f"error: {err}", err=True)
            return EXIT_SPEC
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


def main_shell(body: Callable[[], int]) -> None:
    """Run an entry point's ``body`` and exit with its status, whatever happens.

    Installs the SIGINT/SIGTERM handlers first (``interrupts.install``); an
    interrupt that arrives outside :func:`run` (while modules are imported, or
    as the command ends) exits ``128 + signal`` with one line, never a
    traceback; once the status is known, further signals are ignored.
    """
    interrupts.install()
    try:  # from the first statement after install: a signal may arrive at any of them
        # Floating-point overflow is found and reported by the finiteness checks (the
        # environment probe, the artifact writer); numpy's raw warnings say nothing more.
        warnings.filterwarnings("ignore", message=r"(overflow|invalid value|divide by zero|"
                                                  r"underflow) encountered", category=RuntimeWarning)
        code = body()
    except KeyboardInterrupt:
        try:
            click.echo(_interrupt_message(), err=True)
        except Exception:  # noqa: BLE001 - stderr closed: the status still says it
            pass
        code = interrupted_exit()
    interrupts.quiet()
    try:
        sys.stdout.flush()
    except (BrokenPipeError, OSError):
        # Nothing more can be written; keep the interpreter from complaining at exit.
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
    if interrupts.received() is not None:
        interrupts.exit_after_interrupt(code)
    sys.exit(code)


def traceback_option(f: Callable) -> Callable:
    """``--traceback``: accepted by every group; read by :func:`run` from argv."""
    return click.option("--traceback", is_flag=True, expose_value=False, is_eager=True,
                        help="On an internal error, print the Python traceback.")(f)


def set_option(ctx, param, values) -> dict:
    """Callback of ``--set KEY=VALUE`` (repeatable): learn-setting overrides, checked like
    the spec's own ``learn { }`` settings; a bad one is a usage error (exit 2)."""
    out = {}
    for text in values:
        try:
            key, value = parse_override(text)
        except SettingError as err:
            raise click.BadParameter(str(err), ctx=ctx, param=param) from None
        out[key] = value
    return out


def write_text_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` so that a crash never leaves half a file.

    A file-system failure (a full disk, a read-only directory, a name that is
    too long) is a :class:`UserError` naming the file; the old file is kept.
    """
    try:
        fd, tmp = tempfile.mkstemp(prefix=".spectrl-", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise UserError(f"cannot write {path}: {err.strerror or err}") from None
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
    except BaseException as err:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise UserError(f"cannot write {path}: {err.strerror or err}") from None
        raise


#: How a policy-generator artifact (and a checkpoint) begins: a zip archive whose first
#: member is ``manifest.json`` (``generator/artifact.py``).
_ARTIFACT_HEAD = b"PK\x03\x04"
_ARTIFACT_FIRST_MEMBER = b"manifest.json"


def holds_artifact(path: Path) -> bool:
    """Whether ``path`` is a file that begins as a policy-generator artifact (or a training
    checkpoint) does: a zip archive whose first member is ``manifest.json``. Reads 64
    bytes; nothing is verified (``generator.read_artifact`` does that)."""
    try:
        if not path.is_file():
            return False
        with open(path, "rb") as handle:
            head = handle.read(64)
    except OSError:
        return False
    if len(head) < 30 or not head.startswith(_ARTIFACT_HEAD):
        return False
    name_length = int.from_bytes(head[26:28], "little")
    return head[30:30 + name_length] == _ARTIFACT_FIRST_MEMBER


def _output_path(value: str | None) -> Path | None:
    if value is None:
        return None
    if value in ("", "."):
        raise UserError("the output path is empty; give a file name (e.g. -o build/task.genrl)")
    if value.endswith(("/", os.sep)):
        raise UserError(f"the output path {value!r} names a directory, not a file; give a "
                        f"file name (e.g. {value.rstrip('/' + os.sep) or '.'}/task.genrl)")
    path = Path(value)
    try:
        is_dir = path.is_dir()
    except OSError:   # e.g. a name too long: check_output_path says which, before any work
        is_dir = False
    if is_dir:
        raise UserError(f"{value} is a directory; give a file name for the output")
    return path


def output_file(ctx, param, value: str | None) -> Path | None:
    """A click callback for ``-o FILE`` of a command that writes something other than an
    artifact (``spectrl export``'s model, ``spectrl plot``'s image): a trailing slash or an
    existing directory names no file, exit 1 before any work (``Path`` would drop the
    slash: a training then wrote a file called like the directory meant); an existing
    policy-generator artifact or checkpoint (:func:`holds_artifact`) is refused too, exit
    1: such a command never writes over trained work."""
    path = _output_path(value)
    if path is not None and holds_artifact(path):
        command = ctx.command_path if ctx is not None else "this command"
        raise UserError(f"{value} is a policy-generator artifact (or a training checkpoint); "
                        f"`{command}` does not write over one: give another file name")
    return path


def artifact_output_file(ctx, param, value: str | None) -> Path | None:
    """A click callback for the artifact's ``-o FILE`` (``spectrl run``, ``train``): the
    checks of :func:`output_file` but the last; whether an existing FILE may be
    overwritten depends on the spec and settings, so the command decides it (``--force``)."""
    return _output_path(value)


def check_output_path(path: Path, *siblings: str) -> None:
    """Refuse, before any work is done, an output file that cannot be written.

    ``path`` must have a name, not be a directory, and its directory (created
    if missing) must accept a new file: a temporary file is created and
    removed there. ``siblings`` are suffixes of files written next to it (the
    checkpoint's ``.ckpt``), whose names must be legal too.
    """
    text = str(path)
    if text in ("", "."):  # click turns -o "" into Path("") == Path(".")
        raise UserError("the output path is empty; give a file name (e.g. -o build/task.genrl)")
    if not path.name or text.endswith(os.sep):
        raise UserError(f"the output path {text!r} names no file")
    parent = path.parent
    try:
        limit = os.pathconf(parent if parent.is_dir() else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    for name in (path.name, *(path.name + s for s in siblings)):
        if len(os.fsencode(name)) > limit:
            raise UserError(f"{str(path)[:60]}...: the file name "
                            f"{'of its checkpoint ' if name != path.name else ''}"
                            f"is longer than this file system allows ({limit} bytes)")
    try:
        is_dir = path.is_dir()
    except OSError as err:
        raise UserError(f"cannot write {path}: {err.strerror or err}") from None
    if is_dir:
        raise UserError(f"{path} is a directory; give a file name for the output")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".spectrl-", suffix=".tmp", dir=parent)
    except OSError as err:
        raise UserError(f"cannot write {path}: {err.strerror or err}") from None
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
