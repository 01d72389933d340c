"""Issue 14 (speed of the front end): the shortcuts print, encode and build what the plain
code does.

* the printers' shared ``memo`` (``terms.Memo``) gives the text each call gives alone, and
  ``dump_json``'s (values shared where the IR shares objects) the plain encoding;
* ``symbolic.num``'s fast paths (exact types by identity) return what its general path does;
* the builder's ``move_cache`` (one offset/factor per update rule list, shared by every
  reference) builds the IR, its JSON and its drawing that building each anew does;
* ``symbolic.evaluate``'s memo of Iterate values (one per instance) gives the instances that
  evaluating each expression alone gives.
"""

from __future__ import annotations

import importlib
import json
import math
from fractions import Fraction
from pathlib import Path

import pytest

from spectrl_dsl.ir import build as build_module
from spectrl_dsl.ir import symbolic as sym
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.ir.serialize import dump_json, dump_text, load_json, to_json_obj
from spectrl_dsl.ir.terms import dist_str, pred_str, ref_str, refs
from spectrl_dsl.pipeline import compile_file, compile_source
from spectrl_dsl.render import to_pydot
from example_extras import usable_examples

# the module (``spectrl_dsl.ir`` exports the function ``instantiate`` under its name)
instantiate_module = importlib.import_module("spectrl_dsl.ir.instantiate")
ROOT = Path(__file__).parents[2]
EXAMPLES = usable_examples()

GROW = """env car2d
pred a[k] = reach((k, 1), 0.5)
pred b[k] = reach((k, -1), 0.5) and avoid(box((k, 3), (k + 1, 4)))
pred c[k] = reach((k + 0.5, 0), 0.5)
region wall = box((-1, 5), (1, 6))
task grow {
    init normal((0, 0), 0.3)
    spec repeat k in 1..6 { (achieve a[k] or achieve b[k]); achieve c[k] } ensuring avoid(wall)
    update_pred a shift (0.5, 0)
    update_pred b shift (0.5, 0)
    update_pred b scale 1.1
    update_pred c[k] -> c[k + 1]
    update_init shift (0.5, 0)
}
"""


def _irs():
    yield "grow", compile_source(GROW, "grow.spec")
    for path in EXAMPLES:
        yield path.stem, compile_file(path)


def _preds(ir):
    for v in ir.vertices:
        yield v.region
        if v.final_safety is not None:
            yield v.final_safety
    for e in ir.edges:
        yield e.target
        yield e.safety


@pytest.mark.parametrize("name,ir", list(_irs()), ids=lambda x: x if isinstance(x, str) else "")
def test_printing_with_a_shared_memo_gives_the_same_text(name, ir):
    memo: dict = {}
    for _ in range(2):  # the second round reads every text from the memo
        assert dist_str(ir.init, memo) == dist_str(ir.init)
        for p in _preds(ir):
            assert pred_str(p, memo=memo) == pred_str(p)
            assert pred_str(p, expand=True, memo=memo) == pred_str(p, expand=True)
            for r in refs(p):
                assert ref_str(r, memo) == ref_str(r)
    assert memo


def test_num_fast_paths_agree_with_the_general_path():
    big = 2 ** (sym._MAX_EXACT_BITS + 1)  # past the exact limit (and a float's range)
    cases = [(0, 0, int), (7, 7, int), (-3, -3, int), (2 ** 4000, 2 ** 4000, int),
             (0.5, 0.5, float), (-0.0, -0.0, float), (1e300, 1e300, float),
             (Fraction(1, 3), Fraction(1, 3), Fraction),
             (Fraction(-7, 2), Fraction(-7, 2), Fraction),
             (Fraction(6, 3), 2, int), (Fraction(big, big + 1), 1.0, float), (True, 1, int),
             (False, 0, int)]
    for value, want, kind in cases:
        got = sym.num(value)
        assert type(got) is kind and got == want, value
    for bad in (math.inf, -math.inf, math.nan, big, -big, Fraction(big, 3)):
        with pytest.raises(sym.SymbolicError):
            sym.num(bad)
    with pytest.raises(TypeError):
        sym.num("1")


class _NoCache(dict):
    def __setitem__(self, key, value):  # every offset and factor built anew
        pass


def test_shared_offsets_build_the_same_ir(monkeypatch):
    shared = compile_source(GROW, "grow.spec")
    a1, a2 = (shared.vertex(v).region for v in ("v1", "v4"))
    (r1,), (r2,) = ([r for r in refs(p) if r.name == "a"] for p in (a1, a2))
    assert r1.shift is r2.shift  # one Iterate per coordinate for every reference to a

    original = build_module._Builder.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.move_cache = _NoCache()

    monkeypatch.setattr(build_module._Builder, "__init__", init)
    fresh = compile_source(GROW, "grow.spec")
    (f1,), (f2,) = ([r for r in refs(fresh.vertex(v).region) if r.name == "a"]
                    for v in ("v1", "v4"))
    assert f1.shift is not f2.shift and f1.shift == f2.shift
    assert fresh == shared
    assert dump_json(fresh) == dump_json(shared)
    assert dump_text(fresh) == dump_text(shared)
    assert to_pydot(fresh).to_string() == to_pydot(shared).to_string()


@pytest.mark.parametrize("mode", ["closed", "iterate"])
def test_instances_evaluated_with_the_iterate_memo_are_the_same(mode, monkeypatch):
    irs = list(_irs())
    with_memo = [[instantiate(ir, i, mode=mode) for i in (0, 3, 7)] for _, ir in irs]
    assert sym.evaluate(sym.make_iterate(("o",), (sym.add(sym.Var("o"), sym.Const(1)),),
                                         (sym.Const(0),), sym.Var("i"), 0),
                        {"i": 5}, mode, {}) == 5

    def num(self, e):  # the evaluation before issue 14: no memo
        if self.known is not None:
            e = instantiate_module._replace_known(e, self.known)
        return sym.evaluate(e, self.env, self.mode)

    monkeypatch.setattr(instantiate_module._Eval, "num", num)
    without = [[instantiate(ir, i, mode=mode) for i in (0, 3, 7)] for _, ir in irs]
    assert with_memo == without


@pytest.mark.parametrize("name,ir", list(_irs()), ids=lambda x: x if isinstance(x, str) else "")
def test_dump_json_with_shared_values_is_the_plain_encoding(name, ir):
    plain = json.dumps(to_json_obj(ir), sort_keys=True, separators=(",", ":"),
                       ensure_ascii=False, allow_nan=False) + "\n"
    assert dump_json(ir) == plain
    assert load_json(dump_json(ir)) == ir
