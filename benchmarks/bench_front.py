"""Issue 14's front-end targets in one run, side by side: parse + check of 1,000 and 10,000
generated lines (``bench_parse.generated_spec``) and ``spectrlc compile`` of 100, 1,000 and
4,000 edges with the default outputs (``bench_compile.spec_text``: IR JSON, DOT, SVG, PNG).

    python benchmarks/bench_front.py [--repeat 3] [--lines 1000,10000] [--edges 100,1000,4000]

Each row is the best of ``--repeat`` runs, in CPU seconds (this process for parse + check;
the ``spectrlc`` process and its ``dot`` child for compile, ``getrusage``) and wall seconds,
beside the target (10,000 lines under 1 s, linear in size; 4,000 edges under 8 s wall on two
idle cores).  The load average before and after is printed too: on a shared machine wall
time is inflated by the other work, CPU time much less.  It reports; it asserts nothing.
The two benchmarks it draws on have more: ``bench_parse.py`` (every example, Lark's parser
beside the fast one, issue 13's scale cases) and ``bench_compile.py`` (IR build per edge,
``--emit ir``).
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

if not os.environ.get("PYTHONPATH"):  # run from a checkout; PYTHONPATH picks another one
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_compile import measure_cli  # noqa: E402
from bench_parse import generated_spec  # noqa: E402

from spectrl_dsl.check import check_module  # noqa: E402
from spectrl_dsl.syntax.parser import parse  # noqa: E402

#: (what, size) -> (target in seconds, which clock)
TARGETS = {("lines", 10_000): (1.0, "CPU"), ("edges", 4_000): (8.0, "wall")}


def parse_check(lines: int, repeat: int) -> tuple[float, float]:
    """Best (CPU s, wall s) of parse + check of a generated spec of ``lines`` lines."""
    source = generated_spec(lines)
    best_cpu = best_wall = float("inf")
    for _ in range(repeat):
        gc.collect()
        cpu, wall = time.process_time(), time.perf_counter()
        diagnostics = check_module(parse(source, "<generated>"))
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        assert not [d for d in diagnostics if d.severity == "error"], diagnostics[:1]
        best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
    return best_cpu, best_wall


def _target(kind: str, size: int, cpu: float, wall: float) -> str:
    if (kind, size) not in TARGETS:
        return ""
    limit, clock = TARGETS[kind, size]
    value = cpu if clock == "CPU" else wall
    return f"< {limit:g} s {clock}: {'met' if value < limit else 'MISSED'}"


def _sizes(text: str) -> list[int]:
    return [int(x.replace("_", "")) for x in text.split(",") if x.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--lines", default="1000,10000", help="parse + check sizes (lines)")
    ap.add_argument("--edges", default="100,1000,4000",
                    help="spectrlc compile sizes (edges, multiples of 4)")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    rows = []
    for lines in _sizes(args.lines):
        cpu, wall = parse_check(lines, args.repeat)
        rows.append(("parse + check", f"{lines:,} lines", cpu, wall,
                     f"{cpu / lines * 1e6:.0f} us/line", _target("lines", lines, cpu, wall)))
    for edges in _sizes(args.edges):
        r = measure_cli(max(edges // 4, 1), None, args.repeat)
        rows.append(("spectrlc compile", f"{edges:,} edges", r["cpu"], r["wall"],
                     "default outputs", _target("edges", edges, r["cpu"], r["wall"])))
    load_after = os.getloadavg()[0]
    print(f"issue 14 front end: best of {args.repeat}; load average {load_before:.1f} before, "
          f"{load_after:.1f} after (2 idle cores: 0)")
    print(f"{'phase':<17} {'size':>13} {'CPU s':>7} {'wall s':>7}  {'':<16} target")
    for phase, size, cpu, wall, note, target in rows:
        print(f"{phase:<17} {size:>13} {cpu:>7.3f} {wall:>7.3f}  {note:<16} {target}")


if __name__ == "__main__":
    main()
