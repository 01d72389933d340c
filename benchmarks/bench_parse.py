"""Parse + check time: every shipped example, and generated specs of up to 10,000 lines.

    python benchmarks/bench_parse.py [--lines 10000] [--repeat 3]

Reports figures (best of ``--repeat`` runs); it asserts nothing about time.
Each generated line is one declaration or task item: constants, regions,
predicate families, named predicates combining them, and one task whose spec
sequences achieve-steps over the predicates.
"""

from __future__ import annotations

import argparse
import gc
import time
from pathlib import Path

from spectrl_dsl.check import check_module
from spectrl_dsl.syntax.parser import parse

ROOT = Path(__file__).resolve().parents[1]


def generated_spec(lines: int) -> str:
    """A valid car2d spec of about ``lines`` lines."""
    out = ["env car2d(noise = 0.05)"]
    body = max(lines - 12, 4)
    n = body // 3
    for k in range(n):
        out.append(f"const c{k} = {k % 17} * 0.5 + 1")
    for k in range(n):
        out.append(f"region r{k} = box((c{k}, 0), (c{k} + 1, 2))")
    for k in range(body - 2 * n):
        out.append(f"pred p{k} = inside(r{k % n}) or reach((c{k % n}, 5), 0.5)")
    steps = "; ".join(f"achieve p{k}" for k in range(min(50, body - 2 * n)))
    out += ["task big {", "    init normal((0, 0), 0.3)", f"    spec {steps}",
            "    update_pred p0 shift (0.5, 0)", "    update_init shift (0.5, 0)", "}",
            "train 0..5", "test 6..", "learn {", "    directions = 30", "}"]
    return "\n".join(out) + "\n"


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        gc.collect()
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def measure(source: str, name: str, repeat: int) -> tuple[float, float]:
    parse_s = _best(lambda: parse(source, name), repeat)
    module = parse(source, name)
    diagnostics = check_module(module)
    errors = [d for d in diagnostics if d.severity == "error"]
    if errors:
        raise SystemExit(f"{name}: the benchmark spec has errors: {errors[0]}")
    check_s = _best(lambda: check_module(module), repeat)
    return parse_s, check_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    print(f"{'input':<32} {'lines':>7} {'parse ms':>9} {'check ms':>9} {'total ms':>9}")
    for path in sorted((ROOT / "examples").glob("*.spec")):
        text = path.read_text(encoding="utf-8")
        p, c = measure(text, str(path), args.repeat)
        print(f"{path.name:<32} {text.count(chr(10)):>7} {p*1e3:>9.1f} {c*1e3:>9.1f} "
              f"{(p+c)*1e3:>9.1f}")
    for lines in sorted({1_000, args.lines // 2, args.lines}):
        text = generated_spec(lines)
        p, c = measure(text, f"<generated {lines}>", args.repeat)
        print(f"{'generated':<32} {text.count(chr(10)):>7} {p*1e3:>9.1f} {c*1e3:>9.1f} "
              f"{(p+c)*1e3:>9.1f}")


if __name__ == "__main__":
    main()
