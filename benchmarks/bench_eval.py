"""``spectrl eval`` of instances 0..N-1 on a reach_goal artifact: evaluation time per instance.

    python benchmarks/bench_eval.py [--sizes 1000,10000] [--rollouts R] [--artifact A]

Trains ``examples/reach_goal.spec`` with small settings (``iterations = 5``,
``kappa_iterations = 5``: only evaluation is measured, and the policies' quality
does not change its cost) into a temporary directory unless ``--artifact`` is
given, then runs the real command ``spectrl eval ARTIFACT --instances 0..N-1
--json -q`` in a subprocess for each size and reports the wall time, the time
per instance and how many instances passed. Evaluation unrolls kappa
incrementally over increasing indices (``generator/unroll.py``), so the time
per instance should stay flat as N grows; before issue 11 each instance
unrolled from 0 (0..999 took 66 s, 0..1999 204 s).

It reports, it does not assert (benchmarks/ convention).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def spectrl(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.spectrl", *args],
                          capture_output=True, text=True, env=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000", help="comma-separated N")
    parser.add_argument("--rollouts", type=int, default=None,
                        help="rollouts per instance (default: the artifact's, 1000)")
    parser.add_argument("--artifact", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        artifact = args.artifact
        if artifact is None:
            artifact = Path(tmp) / "reach_goal.genrl"
            start = time.perf_counter()
            done = spectrl("train", str(ROOT / "examples" / "reach_goal.spec"), "-o", str(artifact),
                           "--set", "iterations=5", "--set", "kappa_iterations=5", "-q")
            if done.returncode != 0:
                sys.exit(f"training failed ({done.returncode}):\n{done.stderr}")
            print(f"trained {artifact.name} in {time.perf_counter() - start:.1f} s "
                  f"(iterations = 5, kappa_iterations = 5)")
        print(f"{'instances':>10} {'rollouts':>8} {'seconds':>9} {'ms/instance':>12} {'passed':>7}")
        for n in (int(x) for x in args.sizes.split(",")):
            extra = ["--rollouts", str(args.rollouts)] if args.rollouts else []
            start = time.perf_counter()
            done = spectrl("eval", str(artifact), "--instances", f"0..{n - 1}", "--json", "-q", *extra)
            seconds = time.perf_counter() - start
            if done.returncode != 0:
                sys.exit(f"eval failed ({done.returncode}):\n{done.stderr}")
            doc = json.loads(done.stdout)
            passed = sum(r["passed"] for r in doc["results"])
            print(f"{n:>10} {doc['rollouts']:>8} {seconds:>9.1f} {1000 * seconds / n:>12.2f} "
                  f"{passed:>7}", flush=True)


if __name__ == "__main__":
    main()
