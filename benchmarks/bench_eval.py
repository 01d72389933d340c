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

An instance whose kappa unroll has left the finite range (``max_abs``) has no
policy: it fails without rollouts, so it costs almost nothing. The table says
how many of the N instances were rolled out; with so little training the
unroll of this artifact diverges after some hundred instances, and the time
per *rolled-out* instance is the figure to compare across artifacts.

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
        from spectrl_dsl.generator import load_generator
        from spectrl_dsl.generator.generator import UnrollDiverged

        generator = load_generator(artifact)
        first_diverged = None
        for i in range(max(int(x) for x in args.sizes.split(","))):
            try:
                for key in generator.edges:
                    generator.edge_params(key, i)
            except UnrollDiverged:
                first_diverged = i
                break
        print("kappa unroll: " + ("finite for every instance asked for" if first_diverged is None
                                  else f"diverges from instance {first_diverged} on"))
        print(f"{'instances':>10} {'rolled out':>10} {'rollouts':>8} {'seconds':>9} "
              f"{'ms/instance':>12} {'ms/rolled out':>14} {'passed':>7}")
        for n in (int(x) for x in args.sizes.split(",")):
            extra = ["--rollouts", str(args.rollouts)] if args.rollouts else []
            start = time.perf_counter()
            done = spectrl("eval", str(artifact), "--instances", f"0..{n - 1}", "--json", "-q", *extra)
            seconds = time.perf_counter() - start
            if done.returncode != 0:
                sys.exit(f"eval failed ({done.returncode}):\n{done.stderr}")
            doc = json.loads(done.stdout)
            passed = sum(r["passed"] for r in doc["results"])
            rolled = n if first_diverged is None else min(n, first_diverged)
            print(f"{n:>10} {rolled:>10} {doc['rollouts']:>8} {seconds:>9.1f} "
                  f"{1000 * seconds / n:>12.2f} {1000 * seconds / rolled:>14.2f} {passed:>7}",
                  flush=True)


if __name__ == "__main__":
    main()
