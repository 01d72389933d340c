"""ARS throughput: transitions per CPU-second of base ARS and kappa ARS (a report, not a test).

    python benchmarks/bench_ars.py [--iterations 20] [--repeat 3] [--loop]

For the first edge of ``examples/choice.spec`` (car2d) and of ``examples/tower.spec``
(the two-link arm), at the paper's settings (30 directions x 2 signs + the centre = 61
candidates, ``train_rollouts`` = 5 rollouts each, 15-step episodes, MLP 30-30), runs

* base ARS: ``learn/edges.py:train_base_policy`` on instance 0 (61 x 5 = 305 rollouts
  per iteration);
* kappa ARS: ``learn/edges.py:train_kappa`` (degree 1, full template, the kappa
  regularisation GenRL uses) on instances 1..5 (61 x 5 x 5 = 1,525 rollouts per
  iteration: unroll, rollouts, penalty, softmin and the ARS update included);

each for ``--iterations`` ARS iterations, and reports transitions per CPU-second
(``time.process_time`` of this process: the figure does not depend on what else the
machine runs; one transition = one policy forward and one environment step of one
rollout), the best of ``--repeat`` runs. The same figure as a fraction of a float32
matmul peak measured in the same run, right before each row (``torch.mm`` of 1024 x 1024
matrices on one thread, FLOP/CPU-s; on a shared machine both figures drop together, so
the fraction is the steadier one): a transition costs ``2 * sum(in * out)`` FLOP of the
MLP's layers.

``--compare PATH`` runs the same measurements for the checkout at PATH (its
``spectrl_dsl``, through ``PYTHONPATH``) in a second process *at the same time*, so that
both see the same load, and prints the ratios this checkout / PATH.

``--loop`` adds the straightforward implementation (one rollout at a time, one state at
a time) for comparison. The script uses the library's public learning API only, so it
runs unchanged against another checkout: ``PYTHONPATH=/other/checkout python
benchmarks/bench_ars.py`` measures that one (``--json`` prints the figures as JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

if not os.environ.get("PYTHONPATH"):  # run from a checkout; PYTHONPATH picks another one
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spectrl_dsl.envs import make_env  # noqa: E402
from spectrl_dsl.ir.instantiate import instantiate  # noqa: E402
from spectrl_dsl.learn.ars import ARSConfig  # noqa: E402
from spectrl_dsl.learn.edges import EdgeProblem, train_base_policy, train_kappa  # noqa: E402
from spectrl_dsl.learn.kappa import KappaTemplate  # noqa: E402
from spectrl_dsl.learn.policy import EdgePolicy, PolicyShape  # noqa: E402
from spectrl_dsl.learn.rollout import RowParams, StackedPred, StartPool, edge_reward  # noqa: E402
from spectrl_dsl.pipeline import compile_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPECS = {"car2d": ROOT / "examples/choice.spec", "arm": ROOT / "examples/tower.spec"}
HORIZON, ROLLOUTS, INSTANCES = 15, 5, 6
KAPPA_REGULARIZATION = 0.1   # learn/genrl.py's


def matmul_peak(n: int = 1024, min_cpu: float = 0.3) -> float:
    """float32 FLOP per CPU-second of ``torch.mm`` (n x n) on one thread."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    calls, start = 0, time.process_time()
    while True:
        torch.mm(a, b)
        calls += 1
        spent = time.process_time() - start
        if spent >= min_cpu:
            return 2.0 * n ** 3 * calls / spent


def build(spec: Path) -> tuple[EdgeProblem, list]:
    ir = compile_file(str(spec))
    instances = [instantiate(ir, i) for i in range(INSTANCES)]
    env = make_env(ir.env.name, instances[0].params, ir.env.gym_id)
    shape = PolicyShape(env.obs_dim, env.action_dim, (30, 30))
    try:   # a checkout that has numba kernels (up to 6fded06; --compare against one)
        from spectrl_dsl.jit import compile_for
    except ImportError:   # this one, and any without them
        pass
    else:   # as such a training did before it forked: kernels from the first iteration
        compile_for(env, shape)
    key = ir.edges[0].key
    rng = np.random.default_rng(0)
    pools = [env.reset(rng, inst.init, n=1000, params=inst.params) for inst in instances]
    edges = [inst.edge(*key) for inst in instances]
    problem = EdgeProblem(env=env, shape=shape, instances=tuple(range(INSTANCES)),
                          target=StackedPred([e.target for e in edges]),
                          safety=StackedPred([e.safety for e in edges]),
                          row_params=RowParams.from_instances([i.params for i in instances]),
                          pool=StartPool.from_list(pools, env.state_dim), horizon=HORIZON,
                          allow_start=True, safety_penalty=3.0)
    return problem, instances


def flops_per_transition(shape: PolicyShape) -> int:
    sizes = shape.layer_sizes
    return 2 * sum(i * o for i, o in zip(sizes[:-1], sizes[1:]))


def _cpu(fn) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def bench_base(problem: EdgeProblem, iterations: int, repeat: int) -> dict:
    config = ARSConfig(iterations=iterations)
    best = float("inf")
    for r in range(repeat):
        gen = torch.Generator().manual_seed(r)
        theta0 = problem.shape.init_params(gen)
        rng = np.random.default_rng(r)
        best = min(best, _cpu(lambda: train_base_policy(problem, config, theta0, ROLLOUTS, rng, gen)))
    transitions = iterations * (2 * config.directions + 1) * ROLLOUTS * HORIZON
    return {"cpu_s": best, "transitions": transitions, "per_cpu_s": transitions / best}


def bench_kappa(problem: EdgeProblem, iterations: int, repeat: int) -> dict:
    shape = problem.shape
    config = ARSConfig(iterations=iterations, exploration_noise=0.05)
    template = KappaTemplate(1, shape.num_params)
    others = list(range(1, INSTANCES))
    gen0 = torch.Generator().manual_seed(0)
    base = shape.init_params(gen0)
    rng0 = np.random.default_rng(0)
    # a normaliser fitted on a few base rollouts, as train_kappa receives one
    _, norm = train_base_policy(problem, ARSConfig(iterations=2), base, ROLLOUTS, rng0, gen0)
    best = float("inf")
    for r in range(repeat):
        gen = torch.Generator().manual_seed(r)
        rng = np.random.default_rng(r)
        best = min(best, _cpu(lambda: train_kappa(problem, template, base, norm, others, config,
                                                  ROLLOUTS, 1.0, rng, gen,
                                                  regularization=KAPPA_REGULARIZATION)))
    transitions = iterations * (2 * config.directions + 1) * len(others) * ROLLOUTS * HORIZON
    return {"cpu_s": best, "transitions": transitions, "per_cpu_s": transitions / best}


def bench_loop(problem: EdgeProblem, instances: list, n_rollouts: int = 20) -> dict:
    """One rollout at a time, one state at a time (the implementation batching replaces)."""
    env, shape = problem.env, problem.shape
    gen = torch.Generator().manual_seed(0)
    policy = EdgePolicy(shape, shape.init_params(gen))
    rng = np.random.default_rng(0)
    edge_target, edge_safety = problem.target, problem.safety
    zero = np.zeros(1, dtype=np.int64)
    inst = instances[0]

    def run():
        for _ in range(n_rollouts):
            state = problem.pool.sample(zero, rng)
            trajectory = [state[0]]
            for _t in range(HORIZON):
                action = policy(env.observe(state, inst.params)).numpy()
                state = env.step(state, action, rng, inst.params)
                trajectory.append(state[0])
            q = env.quantities(np.array(trajectory)[None], inst.params)
            edge_reward(edge_target.robustness(q, zero), edge_safety.holds(q, zero), True)
    cpu = _cpu(run)
    return {"cpu_s": cpu, "transitions": n_rollouts * HORIZON,
            "per_cpu_s": n_rollouts * HORIZON / cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--loop", action="store_true", help="also time the per-rollout loop")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--compare", metavar="PATH", help="another checkout, measured alongside")
    args = parser.parse_args()
    other = None
    if args.compare:
        command = [sys.executable, str(Path(__file__).resolve()), "--json",
                   "--iterations", str(args.iterations), "--repeat", str(args.repeat)]
        env = dict(os.environ, PYTHONPATH=str(Path(args.compare).resolve()))
        other = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, text=True)
    torch.set_num_threads(1)  # as training does (learn/rollout.py, torch_threads)
    rows, peaks = [], []
    for env_name, spec in SPECS.items():
        problem, instances = build(spec)
        fpt = flops_per_transition(problem.shape)
        kinds = [("base", bench_base), ("kappa", bench_kappa)]
        if args.loop:
            kinds.append(("loop", lambda p, _i, _r: bench_loop(p, instances)))
        for kind, fn in kinds:
            peak = matmul_peak()
            peaks.append(peak)
            r = fn(problem, args.iterations, args.repeat)
            rows.append({"env": env_name, "ars": kind, **r, "matmul_peak_flops": peak,
                         "peak_fraction": r["per_cpu_s"] * fpt / peak})
    if args.json:
        print(json.dumps({"rows": rows}, indent=1))
        return
    import spectrl_dsl
    print(f"spectrl_dsl from {Path(spectrl_dsl.__file__).parent}; torch threads "
          f"{torch.get_num_threads()}; float32 matmul peak {min(peaks) / 1e9:.0f}-"
          f"{max(peaks) / 1e9:.0f} GFLOP/CPU-s (measured before each row)")
    _table(rows, args.iterations)
    if other is not None:
        theirs = json.loads(other.communicate()[0])["rows"]
        print(f"\n{args.compare}, measured at the same time:")
        _table(theirs, args.iterations)
        print("\nratio (this checkout / the other): transitions per CPU-s, and of peak")
        for mine, base in zip(rows, theirs):
            print(f"{mine['env']:<6} {mine['ars']:<6} {mine['per_cpu_s'] / base['per_cpu_s']:>6.2f}x "
                  f"{mine['peak_fraction'] / base['peak_fraction']:>6.2f}x")


def _table(rows: list, iterations: int) -> None:
    print(f"{'env':<6} {'ARS':<6} {'iterations':>10} {'transitions':>12} {'CPU s':>8} "
          f"{'transitions/CPU-s':>18} {'of peak':>8}")
    for r in rows:
        iters = iterations if r["ars"] != "loop" else "-"
        print(f"{r['env']:<6} {r['ars']:<6} {iters:>10} {r['transitions']:>12,} {r['cpu_s']:>8.3f} "
              f"{r['per_cpu_s']:>18,.0f} {100 * r['peak_fraction']:>7.2f}%")


if __name__ == "__main__":
    main()
