"""CPU per episode of ``spectrl_dsl.evaluate`` (one gymnasium episode at a time through the
instance's controller), a report, not a test.

    python benchmarks/bench_episode.py [--episodes 100] [--instance 7] [ARTIFACT]

Default artifact: ``examples/choice.spec`` trained with seed 0 into a temporary file. To
compare with another checkout, run this script with ``PYTHONPATH=/other/checkout`` on the
same artifact. At 979484e (the controller looked its instance up again at every step)
choice's instance 7 took 127.5 ms of CPU per episode here; with the instance's edge inputs
made once per policy, 42.9 ms (2-core AMD EPYC, 20 episodes, seed 0). ``evaluate`` now runs
its episodes as one batch (``batched=True``, the default); this script times both modes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

if not os.environ.get("PYTHONPATH"):  # run from a checkout; PYTHONPATH picks another one
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spectrl_dsl import api  # noqa: E402
from spectrl_dsl.generator.generator import load_generator  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("artifact", nargs="?")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--instance", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.artifact
        if path is None:
            path = Path(tmp) / "choice.genrl"
            api.train(ROOT / "examples/choice.spec", output=path, seed=0)
        gen = load_generator(path)
        per = {}
        for batched in (False, True):   # side by side in one process
            api.evaluate(gen, args.instance, n_episodes=2, seed=0, batched=batched)  # warm up
            start = time.process_time()
            result = api.evaluate(gen, args.instance, n_episodes=args.episodes, seed=0,
                                  batched=batched)
            per[batched] = (time.process_time() - start) / args.episodes
            print(f"instance {args.instance}, {'batched' if batched else 'one episode at a time'}: "
                  f"{per[batched] * 1000:.2f} ms CPU per episode ({args.episodes} episodes; {result})")
    print(f"batched / one at a time: {per[True] / per[False]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
