"""Parse + check time: every shipped example, generated specs of up to 10,000 lines, and
issue 13's scale cases (long flat chains, many duplicate declarations).

    python benchmarks/bench_parse.py [--lines 10000] [--repeat 3]
                                     [--chain 10000] [--duplicates 70000] [--only scale]

Reports figures (best of ``--repeat`` runs, CPU seconds of this process, so a shared
machine inflates them less than wall time would); it asserts nothing about time.
``benchmarks/bench_front.py`` prints the 1,000- and 10,000-line parse + check figures beside
``spectrlc compile``'s (issue 14's targets) in one table.
``parse`` is ``syntax.parser.parse`` (the recursive-descent fast path, Lark on any
error); the ``lark`` column is the same text through Lark's LALR parser alone
(``parse_with_lark``, the reference), side by side; ``us/line`` shows linearity.
Each generated line is one declaration or task item: constants, regions,
predicate families, named predicates combining them, and one task whose spec
sequences achieve-steps over the predicates.

The scale cases (issue 13), each timed phase by phase:

* a flat chain of ``--chain`` steps, ``achieve a; achieve a; ...``, and the same
  length of ``or``: parse, check, build the IR, validate the training instances
  (``compile_source`` runs exactly these);
* ``--duplicates`` copies of one ``pred`` declaration (one E105 per copy): parse,
  check, and render the diagnostics as ``spectrlc check`` prints them (the first
  50, then "... and N more" and the count), beside rendering all of them.
"""

from __future__ import annotations

import argparse
import gc
import time
from pathlib import Path

from spectrl_dsl.check import check_module
from spectrl_dsl.diagnostics import SpecError, render_all
from spectrl_dsl.ir.build import build_ir
from spectrl_dsl.pipeline import validate_instances
from spectrl_dsl.syntax.parser import parse, parse_with_lark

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


_clock = time.process_time


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        gc.collect()
        start = _clock()
        out = fn()
        best = min(best, _clock() - start)
        del out
    return best


def measure(source: str, name: str, repeat: int) -> tuple[float, float, float]:
    parse_s = _best(lambda: parse(source, name), repeat)
    lark_s = _best(lambda: parse_with_lark(source, name), repeat)
    module = parse(source, name)
    diagnostics = check_module(module)
    errors = [d for d in diagnostics if d.severity == "error"]
    if errors:
        raise SystemExit(f"{name}: the benchmark spec has errors: {errors[0]}")
    check_s = _best(lambda: check_module(module), repeat)
    return parse_s, lark_s, check_s


def _timed(fn) -> tuple[float, object]:
    gc.collect()
    start = _clock()
    out = fn()
    return _clock() - start, out


def chain_spec(n: int, sep: str) -> str:
    return ("env car2d()\npred a = reach((1, 1), 1)\ntask t {\n    spec "
            + sep.join(["achieve a"] * n) + "\n}\n")


def duplicates_spec(n: int) -> str:
    return ("env car2d()\ntask t {\n    spec achieve goal\n}\n"
            + "pred goal = reach((1, 2), 1)\n" * n)


def scale(chain: int, duplicates: int, repeat: int) -> None:
    """Issue 13's cases, phase by phase (best of ``repeat`` for each phase)."""
    print(f"\n{'scale case':<34} {'parse s':>8} {'check s':>8} {'build s':>8} "
          f"{'valid. s':>8} {'total s':>8}")
    for sep, word in (("; ", "sequence"), (" or ", "choice")):
        source = chain_spec(chain, sep)
        times = []
        for _ in range(repeat):
            t_parse, module = _timed(lambda: parse(source))
            t_check, diags = _timed(lambda: check_module(module))
            assert not diags, diags[:1]
            t_build, ir = _timed(lambda: build_ir(module, source=source))
            t_valid, _ = _timed(lambda: validate_instances(ir, source))
            times.append((t_parse, t_check, t_build, t_valid))
        best = min(times, key=sum)
        print(f"{f'flat {word} of {chain:,}':<34} " + " ".join(f"{t:>8.3f}" for t in best)
              + f" {sum(best):>8.3f}")
    source = duplicates_spec(duplicates)
    times = []
    for _ in range(repeat):
        t_parse, module = _timed(lambda: parse(source, "dup.spec"))
        t_check, diags = _timed(lambda: check_module(module))
        err = SpecError(diags, source, "dup.spec")
        t_render, text = _timed(lambda: err.render())
        times.append((t_parse, t_check, t_render, text))
    t_parse, t_check, t_render, text = min(times, key=lambda t: sum(t[:3]))
    t_lark, _ = _timed(lambda: parse_with_lark(source, "dup.spec"))
    t_all, full = _timed(lambda: render_all(err.diagnostics, source, "dup.spec",
                                            max_errors=None))
    tail = text.splitlines()[-2:]
    print(f"{f'{duplicates:,} duplicate preds':<34} {t_parse:>8.3f} {t_check:>8.3f} "
          f"{'':>8} {'':>8} {t_parse + t_check + t_render:>8.3f}")
    print(f"  {len(err.diagnostics):,} diagnostics, {len(source) / 1e6:.1f} MB source: render "
          f"the first 50 + count {t_render:.3f} s ({len(text):,} chars: {tail[0]!r}); "
          f"render all {t_all:.3f} s ({len(full) / 1e6:.1f} MB); Lark's parser alone "
          f"{t_lark:.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chain", type=int, default=10_000)
    ap.add_argument("--duplicates", type=int, default=70_000)
    ap.add_argument("--only", choices=("scale",), default=None,
                    help="run only issue 13's scale cases")
    args = ap.parse_args()
    if args.only == "scale":
        scale(args.chain, args.duplicates, args.repeat)
        return

    print(f"{'input':<28} {'lines':>7} {'parse ms':>9} {'lark ms':>9} {'check ms':>9} "
          f"{'total ms':>9} {'us/line':>8}")

    def row(label: str, text: str, name: str) -> None:
        p, lark, c = measure(text, name, args.repeat)
        lines = max(text.count(chr(10)), 1)
        print(f"{label:<28} {lines:>7} {p*1e3:>9.1f} {lark*1e3:>9.1f} {c*1e3:>9.1f} "
              f"{(p+c)*1e3:>9.1f} {(p+c)*1e6/lines:>8.1f}")

    for path in sorted((ROOT / "examples").glob("*.spec")):
        row(path.name, path.read_text(encoding="utf-8"), str(path))
    for lines in sorted({1_000, args.lines // 2, args.lines}):
        row("generated", generated_spec(lines), f"<generated {lines}>")
    scale(args.chain, args.duplicates, args.repeat)


if __name__ == "__main__":
    main()
