"""The console scripts ``spectrl`` and ``spectrlc`` (``[project.scripts]``).

Imports nothing but ``signal`` (through ``spectrl_dsl.interrupts``) before the
SIGINT/SIGTERM handlers are installed, so that an interrupt while torch,
click and the rest are still being imported exits 130/143 with one line, not
a traceback. Then it runs the command's ``main``.

    python -m spectrl_dsl.cli.entry spectrl eval build/tower.genrl
"""

from __future__ import annotations

import sys

from spectrl_dsl import interrupts


def _start(module: str) -> None:
    interrupts.install()
    try:
        if module == "spectrlc":
            from spectrl_dsl.cli.spectrlc import main
        else:
            from spectrl_dsl.cli.spectrl import main
    except KeyboardInterrupt:
        interrupts.quiet()
        sys.stderr.write("Interrupted.\n" if interrupts.exit_code() == 130
                         else "terminated (SIGTERM).\n")
        sys.exit(interrupts.exit_code())
    main()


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
