"""``spectrl eval`` of instances 0..N-1 on a reach_goal artifact: evaluation time per instance.

    python benchmarks/bench_eval.py [--sizes 1000,10000] [--rollouts R] [--artifact A]
                                    [--sample 16] [--workers W]

Trains ``examples/reach_goal.spec`` with the default method (genrl-ir: kappa off on car2d,
so the policies are the same in every instance and the unroll never diverges) and small
settings (``iterations = 5``: only evaluation is measured, and the policies' quality does
not change its cost) into a temporary directory unless ``--artifact`` is given. Then:

* the one-by-one path, in this process: ``generator.evaluate(i, bound=False)`` on
  ``--sample`` instances at the start of the range and as many at its end (CPU ms per
  instance, every one rolled out);
* batched evaluation in this process, one worker (``batched.evaluate_many``, every
  instance rolled out), on 256 instances (CPU ms per instance), and the ratio of the two;
* the real command ``spectrl eval ARTIFACT --instances 0..N-1 --json -q`` in a subprocess
  for each size (batched, one worker process per usable CPU): wall seconds, CPU seconds
  of the process and its workers, per instance, and how many instances passed; once as
  a user runs it (``default``: instances no start state can reach within the horizon are
  decided without rollouts, ``envs/reach.py``) and once with ``--rollout-all`` (every
  instance rolled out: the rollout throughput), which must give the same verdicts.
  ``CPU ms/rolled`` is the CPU time per instance actually rolled out.

Evaluation unrolls kappa incrementally over increasing indices (``generator/unroll.py``),
so the time per instance stays flat as N grows; before issue 11 each instance unrolled
from 0 (0..999 took 66 s, 0..1999 204 s). An instance whose kappa unroll has left the
finite range has no policy: it fails without rollouts, so it costs almost nothing; the
table says how many of the N instances were rolled out.

It asserts nothing about time (benchmarks/ convention); it does stop if the bound changed
a verdict, which would be a bug.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def spectrl(*args: str, workers: int | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if workers is not None:
        env["SPECTRL_EVAL_WORKERS"] = str(workers)
    return subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.spectrl", *args],
                          capture_output=True, text=True, env=env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000", help="comma-separated N")
    parser.add_argument("--rollouts", type=int, default=None,
                        help="rollouts per instance (default: the artifact's, 1000)")
    parser.add_argument("--artifact", type=Path, default=None)
    parser.add_argument("--sample", type=int, default=16,
                        help="instances evaluated one by one at each end of the range")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of spectrl eval (default: one per usable CPU)")
    args = parser.parse_args()
    sizes = [int(x) for x in args.sizes.split(",")]
    args.sizes_max = max(sizes)
    with tempfile.TemporaryDirectory() as tmp:
        artifact = args.artifact
        if artifact is None:
            artifact = Path(tmp) / "reach_goal.genrl"
            start = time.perf_counter()
            done = spectrl("train", str(ROOT / "examples" / "reach_goal.spec"), "-o", str(artifact),
                           "--set", "iterations=5", "-q")
            if done.returncode != 0:
                sys.exit(f"training failed ({done.returncode}):\n{done.stderr}")
            print(f"trained {artifact.name} in {time.perf_counter() - start:.1f} s "
                  f"(default method, iterations = 5)")
        from spectrl_dsl.generator import load_generator
        from spectrl_dsl.generator.generator import UnrollDiverged

        generator = load_generator(artifact)
        first_diverged = None
        for i in range(args.sizes_max):
            try:
                for key in generator.edges:
                    generator.edge_params(key, i)
            except UnrollDiverged:
                first_diverged = i
                break
        print("kappa unroll: " + ("finite for every instance asked for" if first_diverged is None
                                  else f"diverges from instance {first_diverged} on"))
        sample = [*range(args.sample), *range(max(args.sizes_max - args.sample, args.sample),
                                               args.sizes_max)]
        start = time.process_time()
        for i in sample:   # rolled out (bound=False): the cost of an instance's rollouts
            generator.evaluate(i, args.rollouts, bound=False)
        one_ms = 1000 * (time.process_time() - start) / len(sample)
        from spectrl_dsl.generator.batched import evaluate_many

        start = time.process_time()
        list(evaluate_many(generator, range(256), args.rollouts, workers=1, bound=False))
        batch_ms = 1000 * (time.process_time() - start) / 256
        print(f"in this process, CPU ms per instance: one by one {one_ms:.2f} "
              f"({len(sample)} instances), batched {batch_ms:.2f} (256 instances, one "
              f"worker): {one_ms / batch_ms:.1f}x")
        print(f"{'mode':>12} {'instances':>10} {'rolled out':>10} {'rollouts':>8} {'wall s':>8} "
              f"{'CPU s':>8} {'ms/instance':>12} {'CPU ms/rolled':>14} {'passed':>7}")
        for n in sizes:
            passes = {}
            for mode in ("default", "rollout-all"):
                extra = ["--rollouts", str(args.rollouts)] if args.rollouts else []
                if mode == "rollout-all":
                    extra.append("--rollout-all")
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                done = spectrl("eval", str(artifact), "--instances", f"0..{n - 1}", "--json",
                               "-q", *extra, workers=args.workers)
                seconds = time.perf_counter() - start
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
                if done.returncode != 0:
                    sys.exit(f"eval failed ({done.returncode}):\n{done.stderr}")
                doc = json.loads(done.stdout)
                passes[mode] = [r["passed"] for r in doc["results"]]
                limit = n if first_diverged is None else min(n, first_diverged)
                rolled = sum(1 for r in doc["results"]
                             if r["instance"] < limit and not r["out_of_reach"])
                print(f"{mode:>12} {n:>10} {rolled:>10} {doc['rollouts']:>8} {seconds:>8.1f} "
                      f"{cpu:>8.1f} {1000 * seconds / n:>12.2f} "
                      f"{1000 * cpu / max(rolled, 1):>14.2f} {sum(passes[mode]):>7}", flush=True)
            if passes["default"] != passes["rollout-all"]:
                sys.exit("the reachability bound changed a verdict: a bug (envs/reach.py)")


if __name__ == "__main__":
    main()
