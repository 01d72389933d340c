"""Do compiled kernels pay end to end? Cold-process CPU of whole runs, with and without them.

    python benchmarks/bench_kernels.py [--kernels-at 6fded06] [--repeat 3] [--runs choice,tower]

spectrl_dsl once ran its environments' steps, observations, two policy layers and
genrl-ir's waypoint and goal-frame code as numba kernels (``spectrl_dsl/jit.py``, removed
after 6fded06). A kernel stays in the core only where it saves >= 5% of the CPU of the runs
it serves, measured end to end from a cold process, compile included. This script is that
measurement, repeatable: it checks out ``--kernels-at`` (a commit that has the kernels) in a
temporary ``git worktree`` and runs each command below, in a fresh process each time
(fresh HOME and cache folders, no ``SPECTRL_*``/``NUMBA_*`` variables), in three arms,
alternating, ``--repeat`` times:

* ``kernels``: the old commit with its kernels on (its defaults);
* ``numpy``: the old commit with ``SPECTRL_JIT=0`` (the numpy/torch forms of the same code);
* ``head``: this checkout (no kernels).

With ``--jobs 1`` training runs in one process, where the old commit compiled its kernels
in-process (no forked compile helper): that is how to measure the runs whose kernels crashed.

CPU is the user + system time of the process and every worker it waited for
(``resource.getrusage(RUSAGE_CHILDREN)``), so it does not depend much on what else the
machine runs. It prints one row per run: the kernels that run serves, the median CPU of each
arm, and the kernels' gain ``1 - kernels / numpy``; and it checks that every arm printed the
same summary line (the same counts). The old commit needs numba installed in this
interpreter (``pip install numba``); the script says so and stops otherwise.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: run name -> (spectrl arguments, the kernels of the old commit that the run calls)
RUNS: dict[str, tuple[list[str], str]] = {
    "choice": (["run", "examples/choice.spec", "--instances", "0..9"],
               "car2d_step, car2d_frame_action, goal_frame, detour_next, elementwise/chain layer"),
    "tower": (["run", "examples/tower.spec", "--instances", "0..7"],
              "arm_step, arm_observe, goal_frame, elementwise/chain layer"),
    "reach_goal-genrl": (["run", "examples/reach_goal.spec", "--method", "genrl",
                          "--instances", "0..9"],
                         "car2d_step, chain layer (kappa)"),
    "pendulum": (["run", "examples/pendulum.spec", "--instances", "0..7"],
                 "pendulum_step, pendulum_observe, chain layer"),
    "acrobot": (["run", "examples/acrobot.spec", "--instances", "0..7"],
                "acrobot_rk4, acrobot_observe, chain layer"),
}

_SUMMARY = re.compile(r"successful train .*")


def _clean_env(home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SPECTRL_", "NUMBA_", "PYTHONPATH"))}
    env.update(HOME=str(home), XDG_CACHE_HOME=str(home / ".cache"), PYTHONHASHSEED="0")
    return env


def _run(checkout: Path, args: list[str], extra: dict[str, str], out: Path,
         jobs: int | None = None) -> tuple[float, str]:
    """CPU seconds (the process and its waited-for workers) and the summary line."""
    home = Path(tempfile.mkdtemp(prefix="bench-home-"))
    try:
        env = _clean_env(home)
        env["PYTHONPATH"] = str(checkout)
        env.update(extra)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run(
            [sys.executable, "-c", "from spectrl_dsl.cli.entry import spectrl; spectrl()",
             *args, "--retrain", "-q", "-o", str(out),
             *(["--jobs", str(jobs)] if jobs else [])],
            cwd=checkout, env=env, capture_output=True, text=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        shutil.rmtree(home, ignore_errors=True)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:   # a crash is a result too (the kernels aborted on fresh machines)
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        return cpu, f"exit {done.returncode}: {last[:120]}"
    found = _SUMMARY.search(done.stdout + done.stderr)
    return cpu, found.group(0).strip() if found else "(no summary)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kernels-at", default="6fded06",
                        help="a commit with spectrl_dsl/jit.py (default: 6fded06, the last)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=None,
                        help="spectrl run --jobs (1: one process, where the old commit compiles "
                             "its kernels in-process instead of in forked helpers, which crash)")
    parser.add_argument("--runs", default=",".join(RUNS),
                        help=f"comma-separated, of: {', '.join(RUNS)}")
    args = parser.parse_args(argv)
    runs = [r.strip() for r in args.runs.split(",") if r.strip()]
    unknown = [r for r in runs if r not in RUNS]
    if unknown:
        parser.error(f"unknown run(s) {', '.join(unknown)}; known: {', '.join(RUNS)}")
    try:
        import numba  # noqa: F401 - only the old commit's kernels need it
    except ImportError:
        parser.error("the old commit's kernels need numba in this interpreter: pip install numba")

    work = Path(tempfile.mkdtemp(prefix="bench-kernels-"))
    old = work / "old"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                    args.kernels_at], check=True, capture_output=True)
    arms = {"kernels": (old, {}), "numpy": (old, {"SPECTRL_JIT": "0"}), "head": (ROOT, {})}
    try:
        print(f"| run | kernels it calls ({args.kernels_at}) | CPU kernels | CPU numpy "
              f"| CPU head | gain of the kernels | same counts |")
        print("|---|---|---|---|---|---|---|")
        for name in runs:
            spectrl_args, kernels = RUNS[name]
            cpu: dict[str, list[float]] = {arm: [] for arm in arms}
            crashed: dict[str, str] = {}
            summaries: set[str] = set()
            for _ in range(args.repeat):
                for arm, (checkout, extra) in arms.items():
                    seconds, summary = _run(checkout, spectrl_args, extra,
                                            work / f"{name}-{arm}.genrl", args.jobs)
                    if summary.startswith("exit "):
                        crashed[arm] = summary
                        continue
                    cpu[arm].append(seconds)
                    summaries.add(summary)
            cells = " | ".join(
                f"crashed ({crashed[a]})" if a in crashed else
                f"{statistics.median(cpu[a]):.1f} s ({', '.join(f'{x:.1f}' for x in cpu[a])})"
                for a in arms)
            gain = ("-" if crashed.keys() & {"kernels", "numpy"} else
                    f"{1.0 - statistics.median(cpu['kernels']) / statistics.median(cpu['numpy']):+.1%}")
            same = "yes" if len(summaries) == 1 else "no: " + " / ".join(sorted(summaries))
            print(f"| {name} | {kernels} | {cells} | {gain} | {same} |", flush=True)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                       capture_output=True)
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
