"""Compile time as the abstract graph grows (10, 100, 1,000, 4,000 edges).

The spec is a long repeated choice, each level `(achieve a[k] or achieve b[k]); achieve
c[k]` (4 edges per level, the last level's choice merges at c[k]), sequenced `levels`
times with `repeat k in 1..levels`; every predicate depends on the instance through a
shift rule.  Reports, per size, the best of a few runs of parse + build_ir (the checker
is left out: it is measured with the front end), the time per edge and the growth ratio
between sizes (linear growth: ratio ~ 1 per edge).

Then ``spectrlc compile`` itself, as a user runs it, for 100, 1,000 and 4,000 edges: with
the default outputs (IR JSON, DOT, SVG and PNG; Graphviz's ``dot`` lays the graph out once
for both images, with ``nslimit=0`` above 1,000 edges: ``render.layout_flags``) and with
``--emit ir``; wall seconds and CPU seconds (the process and its ``dot`` child,
``getrusage``), the best of ``--repeat`` runs.  ``benchmarks/bench_front.py`` prints these
compile figures beside parse + check's (issue 14's targets) in one table.

    python benchmarks/bench_compile.py [--repeat 1] [--no-cli]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if not os.environ.get("PYTHONPATH"):  # run from a checkout; PYTHONPATH picks another one
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spectrl_dsl.ir.build import build_ir  # noqa: E402
from spectrl_dsl.ir.instantiate import instantiate  # noqa: E402
from spectrl_dsl.ir.serialize import dump_json  # noqa: E402
from spectrl_dsl.syntax.parser import parse  # noqa: E402


def spec_text(levels: int) -> str:
    return f"""env car2d
pred a[k] = reach((k, 1), 0.5)
pred b[k] = reach((k, -1), 0.5)
pred c[k] = reach((k + 0.5, 0), 0.5)
region wall = box((-1, 5), (1, 6))
task grow {{
    init normal((0, 0), 0.3)
    spec repeat k in 1..{levels} {{ (achieve a[k] or achieve b[k]); achieve c[k] }} ensuring avoid(wall)
    update_pred a shift (0.5, 0)
    update_pred b shift (0.5, 0)
    update_pred c[k] -> c[k + 1]
    update_init shift (0.5, 0)
}}
"""


def measure(levels: int, repeats: int = 3) -> dict:
    text = spec_text(levels)
    best_build = best_total = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        module = parse(text, "grow.spec")
        t1 = time.perf_counter()
        ir = build_ir(module, source=text, filename="grow.spec")
        t2 = time.perf_counter()
        best_build = min(best_build, t2 - t1)
        best_total = min(best_total, t2 - t0)
    t3 = time.perf_counter()
    instantiate(ir, 10_000)
    t4 = time.perf_counter()
    dump_json(ir)
    t5 = time.perf_counter()
    return {"edges": len(ir.edges), "vertices": len(ir.vertices), "build": best_build,
            "total": best_total, "instantiate": t4 - t3, "json": t5 - t4}


def measure_cli(levels: int, emit: str | None, repeat: int) -> dict:
    """``spectrlc compile`` of the ``levels`` spec in a fresh process: best wall and CPU s."""
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", str(root))
    best_wall = best_cpu = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "grow.spec"
        spec.write_text(spec_text(levels), encoding="utf-8")
        command = [sys.executable, "-m", "spectrl_dsl.cli.spectrlc", "compile", str(spec),
                   "-o", str(Path(tmp) / "out")] + (["--emit", emit] if emit else [])
        for _ in range(repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            # cwd: not a checkout, whose spectrl_dsl `python -m` would import first
            subprocess.run(command, check=True, env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            best_wall, best_cpu = min(best_wall, wall), min(best_cpu, cpu)
    return {"wall": best_wall, "cpu": best_cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--no-cli", action="store_true", help="skip the spectrlc compile runs")
    args = parser.parse_args()
    rows = [measure(n) for n in (3, 25, 250, 1000)]
    print(f"{'edges':>6} {'vertices':>8} {'parse+build s':>13} {'build s':>8} "
          f"{'us/edge':>8} {'growth/edge':>11} {'inst(10k) s':>11} {'json s':>7}")
    prev = None
    for r in rows:
        per_edge = r["build"] / r["edges"] * 1e6
        growth = "" if prev is None else f"{per_edge / prev:.2f}"
        print(f"{r['edges']:>6} {r['vertices']:>8} {r['total']:>13.4f} {r['build']:>8.4f} "
              f"{per_edge:>8.1f} {growth:>11} {r['instantiate']:>11.4f} {r['json']:>7.3f}")
        prev = per_edge
    big = next(r for r in rows if r["edges"] >= 1000)
    print(f"\n1,000-edge spec: parse + build {big['total']:.3f} s "
          f"({'under' if big['total'] < 2 else 'OVER'} the 2 s target)")
    if args.no_cli:
        return
    print(f"\nspectrlc compile (a fresh process; best of {args.repeat})")
    print(f"{'edges':>6} {'default wall s':>14} {'default CPU s':>13} {'--emit ir wall s':>16} "
          f"{'--emit ir CPU s':>15}")
    for levels in (25, 250, 1000):
        full = measure_cli(levels, None, args.repeat)
        ir_only = measure_cli(levels, "ir", args.repeat)
        print(f"{4 * levels:>6} {full['wall']:>14.2f} {full['cpu']:>13.2f} {ir_only['wall']:>16.2f} "
              f"{ir_only['cpu']:>15.2f}")


if __name__ == "__main__":
    main()
