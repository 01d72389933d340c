"""The compiler's own diagnostics (E6xx) on small bad specs."""

from __future__ import annotations

import pytest

from spectrl_dsl.diagnostics import SpecError

from .helpers import compile_text, task


def _error(text):
    with pytest.raises(SpecError) as info:
        compile_text(text)
    return info.value.diagnostics[0]


def test_no_task_is_e609():
    assert _error("pred g = reach((0, 0), 1)\n").code == "E609"


def test_task_without_spec_is_e609():
    assert _error("task t { }\n").code == "E609"


def test_recursive_predicate_is_e606():
    d = _error("pred p = q\npred q = p and p\ntask t { spec achieve p }\n")
    assert d.code == "E606" and "itself" in d.message


def test_recursive_spec_is_e606():
    d = _error(task("s", decls="spec s = achieve a; s\n"))
    assert d.code == "E606"


def test_repeat_zero_is_e607():
    assert _error(task("repeat 0 { achieve a }")).code == "E607"


def test_empty_repeat_range_is_e607():
    assert _error(task("repeat k in 3..1 { achieve a }")).code == "E607"


def test_base_family_index_below_zero_is_e601():
    d = _error("pred g[j] = reach((j, 0), 1)\ntask t { spec achieve g[0 - 1] }\n")
    assert d.code == "E601" and "-1" in d.message and d.span.line == 3


def test_rewrite_into_another_family_is_e610():
    d = _error("pred f[j] = reach((j, 0), 1)\npred g[j] = reach((0, j), 1)\n"
               "task t { spec achieve f[1]\n update_pred f[j] -> g[j] }\n")
    assert d.code == "E610" and "same family" in d.message


def test_shift_of_wrong_dimension_is_e610():
    d = _error("pred g = reach((0, 0), 1)\n"
               "task t { spec achieve g\n update_pred g shift (1, 2, 3) }\n")
    assert d.code == "E610" and "3-vector" in d.message


def test_scale_without_extent_is_e610():
    d = _error("env acrobot\npred up = tip_above(1)\n"
               "task t { spec achieve up\n update_pred up scale 2 }\n")
    assert d.code == "E610" and "no extent" in d.message


def test_update_init_without_init_is_e610():
    assert _error(task("achieve a", "  update_init shift (1, 0)\n")).code == "E610"


def test_env_update_of_unknown_parameter_is_e610():
    assert _error(task("achieve a", "  update_env mass += 1\n")).code == "E610"


def test_negative_constant_eps_is_e603():
    d = _error("pred g = reach((0, 0), -1)\ntask t { spec achieve g }\n")
    assert d.code == "E603" and "eps" in d.message


def test_bad_learn_setting_is_e611():
    assert _error(task("achieve a") + "learn { directions = 0 }\n").code == "E611"


def test_learn_overrides_defaults():
    ir = compile_text(task("achieve a") + "learn { directions = 20 hidden = (16, 16) }\n")
    assert ir.learn["directions"] == 20 and ir.learn["hidden"] == (16, 16)
    assert ir.learn["top_directions"] == 8 and ir.learn.explicit == ("directions", "hidden")


def test_default_train_and_open_test():
    ir = compile_text(task("achieve a") + "test 8..\n")
    assert ir.train.indices() == (0, 1, 2, 3, 4, 5)
    assert ir.test.is_open and 1000 in ir.test and 7 not in ir.test


@pytest.mark.parametrize("spec", ["repeat k in 1..3000000000 { achieve g[k] }",
                                  "repeat 3000 { repeat 3000 { achieve g[1] } }",
                                  "repeat 99999999999 { achieve g[1] }"])
def test_a_huge_repeat_is_e607_not_a_memory_blow_up(spec):
    """A count written by mistake (or by a fuzzer: it once took the test run to 24 GB) is
    refused before anything of that size is built."""
    from spectrl_dsl.diagnostics import SpecError
    from spectrl_dsl.pipeline import compile_source

    text = ("env car2d\npred g[k] = reach((5 * k, 5 * k), 1)\n"
            f"task t {{\n    init normal((0, 0), 0.3)\n    spec {spec}\n}}\ntrain 0..1\n")
    with pytest.raises(SpecError) as err:
        compile_source(text, "huge.spec")
    assert err.value.diagnostics[0].code == "E607"
    assert "at most 100000" in err.value.diagnostics[0].message


def test_an_instance_range_past_the_largest_index_is_e601_at_once():
    """``train 0..3000000000`` is refused before its instances are listed (it once took the
    crash test to a MemoryError)."""
    from spectrl_dsl.pipeline import compile_source

    text = ("env car2d\npred g = reach((1, 1), 1)\ntask t {\n    init normal((0, 0), 0.3)\n"
            "    spec achieve g\n}\ntrain 0..3000000000\n")
    with pytest.raises(SpecError) as err:
        compile_source(text, "big.spec")
    d = err.value.diagnostics[0]
    assert d.code == "E601" and "3000000000" in d.message and "1000000" in d.message
    assert d.span.line == 7
