"""The console scripts ``spectrl`` and ``spectrlc`` (``[project.scripts]``).

Imports nothing but ``signal`` (through ``spectrl_dsl.interrupts``) before the
SIGINT/SIGTERM handlers are installed. The imports that follow (click, torch,
...) run as a deferred section: an interrupt meanwhile is honoured as soon as
they are done, with one line and exit 130/143, never a traceback (torch's
import, cut half-way by ``KeyboardInterrupt``, was seen to abort the
interpreter). Then it runs the command's ``main``. ``run`` and ``train`` import torch
themselves, in the same kind of section (``interrupts.shielded``), once they have compiled
the spec and started their kernels' compile beside the import (``cli/spectrl.py``).

    python -m spectrl_dsl.cli.entry spectrl eval build/tower.genrl
"""

from __future__ import annotations

import os
import sys

from spectrl_dsl import interrupts


#: Arguments after which a command only prints text (help or version): no torch needed.
_TEXT_ONLY = ("-h", "--help", "--version")


#: Commands that import torch themselves, once they have started their kernels' compile
#: (``cli/spectrl.py``'s ``_train``: the compile runs beside the import).
_OWN_BACKEND = ("run", "train")


def needs_backend(argv: list[str]) -> bool:
    """Whether ``spectrl ARGV`` runs a command that will import torch: not for no
    arguments, ``--help``/``-h`` or ``--version`` anywhere (``spectrl``, ``spectrl
    --version``, ``spectrl render --help``), which print and exit in a tenth of a second."""
    return bool(argv) and not any(arg in _TEXT_ONLY for arg in argv)


def imports_backend_here(argv: list[str]) -> bool:
    """Whether :func:`_start` imports torch before ``spectrl ARGV`` runs: where it will
    be needed (:func:`needs_backend`), but not for ``run`` and ``train``, which import it
    themselves, as this does, in a section no signal cuts (``interrupts.shielded``)."""
    command = next((arg for arg in argv if not arg.startswith("-")), None)
    return needs_backend(argv) and command not in _OWN_BACKEND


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
            if imports_backend_here(sys.argv[1:]):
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


#: ``spectrlc`` multiplies no large matrices (its only numpy work is the environment probe of
#: ``check``, a few rows): OpenBLAS's thread pool, started when numpy is imported, cost about
#: a third of the CPU of a ``check`` (``benchmarks/bench_check_cpu.py``). Its public
#: variable, set before numpy is imported and only where the user has not set it.
_SPECTRLC_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def spectrlc() -> None:
    for name, value in _SPECTRLC_ENV.items():
        os.environ.setdefault(name, value)
    _start("spectrlc")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ("spectrl", "spectrlc"):
        sys.stderr.write("usage: python -m spectrl_dsl.cli.entry {spectrl|spectrlc} ARGS...\n")
        sys.exit(2)
    name = sys.argv.pop(1)
    spectrlc() if name == "spectrlc" else spectrl()
