"""CPU of ``spectrlc check FILE`` from a cold process, as shipped and without the one
setting that keeps OpenBLAS's thread pool from starting (a report, not a test).

    python benchmarks/bench_check_cpu.py [--repeat 9] [FILE ...]   (default: examples/tower.spec)

``spectrlc`` sets ``OPENBLAS_NUM_THREADS=1`` before numpy is imported, unless the variable is
set (``cli/entry.py``). The two arms alternate, each in a fresh process; CPU = user + system
of the child (``resource.getrusage(RUSAGE_CHILDREN)``). The "without" arm sets the variable
to the machine's CPU count, which is what OpenBLAS starts when it is unset.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the console script beside this interpreter, as a user runs it
_SPECTRLC = str(Path(sys.executable).with_name("spectrlc"))


def _cpu(args: list[str], env: dict[str, str]) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run([_SPECTRLC, "check", *args], env=env, cwd=ROOT, capture_output=True,
                          text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("files", nargs="*", default=["examples/tower.spec"])
    args = parser.parse_args()
    base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    arms = {"as shipped": base, "OpenBLAS threads": {**base,
                                                     "OPENBLAS_NUM_THREADS": str(os.cpu_count())}}
    cpu: dict[str, list[float]] = {arm: [] for arm in arms}
    _cpu(args.files, base)   # warm the .pyc files
    for _ in range(args.repeat):
        for arm, env in arms.items():
            cpu[arm].append(_cpu(args.files, env))
    shipped, threads = (statistics.median(cpu[a]) for a in arms)
    print(f"spectrlc check {' '.join(args.files)}: median CPU {shipped:.3f} s as shipped, "
          f"{threads:.3f} s with OpenBLAS's threads ({1 - shipped / threads:.0%} less), "
          f"{args.repeat} alternating runs each")
    return 0


if __name__ == "__main__":
    sys.exit(main())
