"""Batched environment step throughput beside gymnasium's own (a report, not a test).

    python benchmarks/bench_envs.py [--quick]

For each built-in and batch size B, states stepped per second by
``make_env(name).step`` (states/s), and, for the classic-control ones and
car2d, gymnasium's single env, SyncVectorEnv (B copies; car2d through our
registered ``spectrl/Car2D-v0``) and, for cartpole, CartPoleVectorEnv.
Ratios are batched / SyncVectorEnv and batched / CartPoleVectorEnv at the
same B.  Everything runs in this one process on the same machine.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
from spectrl_dsl.envs import make_env  # noqa: E402

GYM_IDS = {"car2d": "spectrl/Car2D-v0", "arm2link": "spectrl/Arm2Link-v0",
           "cartpole": "CartPole-v1", "pendulum": "Pendulum-v1", "acrobot": "Acrobot-v1"}


def _rate(fn, states_per_call: int, min_time: float) -> float:
    fn()  # warm-up
    calls, start = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return calls * states_per_call / elapsed


def bench_batched(name: str, B: int, min_time: float) -> float:
    env = make_env(name)
    rng = np.random.default_rng(0)
    box = {"s": env.reset(rng, n=B)}
    actions = rng.uniform(-1, 1, (B, env.action_dim))

    def step():
        box["s"] = env.step(box["s"], actions, rng)
    return _rate(step, B, min_time)


def bench_single(name: str, min_time: float) -> float:
    env = gym.make(GYM_IDS[name])
    env.reset(seed=0)
    a = env.action_space.sample()

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return _rate(step, 1, min_time)


def bench_sync(name: str, B: int, min_time: float) -> float:
    vec = gym.make_vec(GYM_IDS[name], num_envs=B, vectorization_mode="sync")
    vec.reset(seed=0)
    a = vec.action_space.sample()
    return _rate(lambda: vec.step(a), B, min_time)


def bench_cartpole_vector(B: int, min_time: float) -> float:
    vec = gym.make_vec("CartPole-v1", num_envs=B, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    a = vec.action_space.sample()
    return _rate(lambda: vec.step(a), B, min_time)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter timings, fewer sizes")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    min_time = 0.15 if args.quick else 0.5
    sizes = [1, 10, 100, 1000, 10000, 100000]
    sync_sizes = {1, 10, 100, 1000} if not args.quick else {1, 100, 1000}
    print(f"{'env':9} {'B':>7} {'batched st/s':>14} {'gym single':>11} {'Sync st/s':>11} "
          f"{'x Sync':>8} {'CPVec st/s':>11} {'x CPVec':>8}")
    for name in GYM_IDS:
        single = bench_single(name, min_time)
        for B in sizes:
            batched = bench_batched(name, B, min_time)
            sync = bench_sync(name, B, min_time) if B in sync_sizes else None
            cpv = bench_cartpole_vector(B, min_time) if name == "cartpole" else None
            cells = [f"{name:9}", f"{B:>7}", f"{batched:>14,.0f}",
                     f"{single:>11,.0f}" if B == 1 else f"{'':>11}",
                     f"{sync:>11,.0f}" if sync else f"{'-':>11}",
                     f"{batched / sync:>7.1f}x" if sync else f"{'-':>8}",
                     f"{cpv:>11,.0f}" if cpv else f"{'-':>11}",
                     f"{batched / cpv:>7.2f}x" if cpv else f"{'-':>8}"]
            print(" ".join(cells), flush=True)


if __name__ == "__main__":
    main()
