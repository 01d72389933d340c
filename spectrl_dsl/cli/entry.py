"""The console scripts ``spectrl`` and ``spectrlc`` (``[project.scripts]``).

Imports nothing but ``signal`` (through ``spectrl_dsl.interrupts``) before the
SIGINT/SIGTERM handlers are installed. The imports that follow (click, torch,
...) run as a deferred section: an interrupt meanwhile is honoured as soon as
they are done, with one line and exit 130/143, never a traceback (torch's
import, cut half-way by ``KeyboardInterrupt``, was seen to abort the
interpreter). Then it runs the command's ``main``.

    python -m spectrl_dsl.cli.entry spectrl eval build/tower.genrl
"""

from __future__ import annotations

import sys

from spectrl_dsl import interrupts


#: Arguments after which a command only prints text (help or version): no torch needed.
_TEXT_ONLY = ("-h", "--help", "--version")


def needs_backend(argv: list[str]) -> bool:
    """Whether ``spectrl ARGV`` runs a command that will import torch: not for no
    arguments, ``--help``/``-h`` or ``--version`` anywhere (``spectrl``, ``spectrl
    --version``, ``spectrl render --help``), which print and exit in a tenth of a second."""
    return bool(argv) and not any(arg in _TEXT_ONLY for arg in argv)


def _start(module: str) -> None:
    interrupts.install()
    # Imports are never cut: torch's import, interrupted half-way, can abort the
    # interpreter (SIGABRT) or re-raise the signal at exit. A signal that arrives
    # meanwhile is recorded and honoured once they are done (a second or two).
    # torch is imported here, up front, only for a command that will use it.
    with interrupts.deferred():
        if module == "spectrlc":
            from spectrl_dsl.cli.spectrlc import main
        else:
            from spectrl_dsl.cli.spectrl import main
            if needs_backend(sys.argv[1:]):
                import spectrl_dsl.generator.artifact  # noqa: F401 - torch, numpy, safetensors
    try:  # a signal just after the deferred section, before main's own handling begins
        if interrupts.received() is None:
            main()   # exits (SystemExit) with the command's status
    except KeyboardInterrupt:
        pass
    interrupts.quiet()
    sys.stderr.write("Interrupted.\n" if interrupts.exit_code() == 130
                     else "terminated (SIGTERM).\n")
    interrupts.exit_after_interrupt(interrupts.exit_code())


def spectrl() -> None:
    _start("spectrl")


def spectrlc() -> None:
    _start("spectrlc")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ("spectrl", "spectrlc"):
        sys.stderr.write("usage: python -m spectrl_dsl.cli.entry {spectrl|spectrlc} ARGS...\n")
        sys.exit(2)
    name = sys.argv.pop(1)
    _start(name)
