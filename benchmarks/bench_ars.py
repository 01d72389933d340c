"""ARS throughput: batched evaluation vs a straightforward per-rollout Python loop.

    python benchmarks/bench_ars.py [--spec examples/choice.spec] [--repeat 5]

Measures policy-evaluation transitions per second (one transition = one
policy forward pass and one environment step of one rollout) for the kappa-ARS
objective at the paper's settings: 30 directions x 2 signs + the centre = 61
candidates, 6 training instances, ``train_rollouts`` (5) rollouts each,
15-step episodes, MLP 30-30. Both implementations run the same policies,
environment, predicates and reward (``learn/rollout.py``):

* batched: one ``evaluate`` call of ``learn/edges.py`` (all 61 x 6 x 5 rollouts
  as array operations, a loop over the 15 time steps only);
* loop: for every candidate, instance and rollout, a Python loop over time that
  evaluates the policy on one state and steps the environment one state at a
  time (timed on a subset of candidates; transitions per second do not depend
  on how many candidates are timed).

It reports, it does not assert (benchmarks/ convention).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from spectrl_dsl.envs import make_env
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.learn.edges import EdgeProblem
from spectrl_dsl.learn.kappa import KappaTemplate
from spectrl_dsl.learn.policy import EdgePolicy, PolicyShape
from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool, edge_reward
from spectrl_dsl.pipeline import compile_file


def build(spec: str, n_instances: int):
    ir = compile_file(spec)
    instances = [instantiate(ir, i) for i in range(n_instances)]
    env = make_env(ir.env.name, instances[0].params, ir.env.gym_id)
    shape = PolicyShape(env.obs_dim, env.action_dim, (30, 30))
    key = ir.edges[0].key
    rng = np.random.default_rng(0)
    pools = [env.reset(rng, inst.init, n=1000, params=inst.params) for inst in instances]
    edges = [inst.edge(*key) for inst in instances]
    problem = EdgeProblem(env=env, shape=shape, instances=tuple(range(n_instances)),
                          target=StackedPred([e.target for e in edges]),
                          safety=StackedPred([e.safety for e in edges]),
                          row_params=RowParams.from_instances([i.params for i in instances]),
                          pool=StartPool.from_list(pools, env.state_dim), horizon=15,
                          allow_start=True)
    return ir, instances, env, shape, problem, key


def candidates(shape, n_instances, directions=30, seed=0):
    gen = torch.Generator().manual_seed(seed)
    base = shape.init_params(gen)
    template = KappaTemplate(1, shape.num_params)
    kappa = template.identity().reshape(-1)
    deltas = torch.randn(directions, kappa.shape[0], generator=gen)
    flat = torch.cat([kappa + 0.05 * deltas, kappa - 0.05 * deltas, kappa.unsqueeze(0)])
    unrolled = template.unroll(base, template.reshape(flat), list(range(n_instances)))
    return unrolled.params  # (61, n, P)


def batched(problem, params, rollouts, rng):
    C, n, _ = params.shape
    flat = params.reshape(C * n, -1)
    mean, std = np.zeros(problem.shape.obs_dim), np.ones(problem.shape.obs_dim)
    out = problem.run(flat, np.tile(np.arange(n), C), rollouts, rng, mean, std, share_starts=C)
    return out.reward.reshape(C, n, rollouts).mean(axis=2)


def loop(problem, instances, key, params, rollouts, rng, n_candidates):
    """The straightforward implementation: one rollout at a time, one state at a time."""
    env, shape = problem.env, problem.shape
    rewards = np.zeros((n_candidates, len(instances)))
    for c in range(n_candidates):
        for k, inst in enumerate(instances):
            policy = EdgePolicy(shape, params[c, k])
            edge = inst.edge(*key)
            target, safety = StackedPred([edge.target]), StackedPred([edge.safety])
            total = 0.0
            for _ in range(rollouts):
                state = problem.pool.sample(np.array([k]), rng)
                trajectory = [state[0]]
                for _t in range(problem.horizon):
                    action = policy(env.observe(state, inst.params)).numpy()
                    state = env.step(state, action, rng, inst.params)
                    trajectory.append(state[0])
                q = env.quantities(np.array(trajectory)[None], inst.params)
                r = target.robustness(q, np.zeros(1, dtype=np.int64))
                safe = safety.holds(q, np.zeros(1, dtype=np.int64))
                total += edge_reward(r, safe, True)[0][0]
            rewards[c, k] = total / rollouts
    return rewards


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spec", default="examples/choice.spec")
    parser.add_argument("--instances", type=int, default=6)
    parser.add_argument("--rollouts", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--loop-candidates", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)  # as training does (learn/rollout.py, torch_threads)
    ir, instances, env, shape, problem, key = build(args.spec, args.instances)
    params = candidates(shape, args.instances)
    C = params.shape[0]
    rng = np.random.default_rng(1)
    batched(problem, params, args.rollouts, rng)  # warm-up
    times = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        batched(problem, params, args.rollouts, rng)
        times.append(time.perf_counter() - start)
    best = min(times)
    per_call = C * args.instances * args.rollouts * problem.horizon
    batched_tps = per_call / best
    k = args.loop_candidates
    start = time.perf_counter()
    loop(problem, instances, key, params, args.rollouts, rng, k)
    loop_time = time.perf_counter() - start
    loop_tps = k * args.instances * args.rollouts * problem.horizon / loop_time
    print(f"{ir.name} edge {key[0]}->{key[1]} ({env.name}), torch threads {torch.get_num_threads()}")
    print(f"one kappa-ARS evaluation: {C} candidates x {args.instances} instances x "
          f"{args.rollouts} rollouts x {problem.horizon} steps = {per_call:,} transitions")
    print(f"{'implementation':<12} {'seconds/evaluation':>20} {'transitions/s':>16}")
    print(f"{'batched':<12} {best:>20.4f} {batched_tps:>16,.0f}")
    print(f"{'loop':<12} {loop_time / k * C:>20.2f} {loop_tps:>16,.0f}   (timed on {k} candidates)")
    print(f"speed-up: {batched_tps / loop_tps:.0f}x")


if __name__ == "__main__":
    main()
