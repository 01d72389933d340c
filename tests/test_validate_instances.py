"""Compile-time validation of the training and listed test instances (pipeline phase 5)."""

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.pipeline import compile_source

TOWER = """env arm2link(l1 = 10, l2 = 10)
pred block[j] = inside(box((2, 2 * j), (4, 2 * j + 2)))
task destack {
    spec achieve block[3]
    update_pred block[j] -> block[j - 1]
}
"""


def _error(source: str) -> SpecError:
    with pytest.raises(SpecError) as info:
        compile_source(source, "t.spec")
    return info.value


def test_default_training_set_out_of_range_is_reported_with_rule_and_set():
    err = _error(TOWER)
    (d,) = err.diagnostics
    assert d.code == "E601"
    assert d.message.startswith("training instance 4 is out of range")
    assert (d.span.line, d.span.column) == (5, 5)
    assert any("`train 0..5` (the default)" in n for n in d.notes)
    assert "0..3" in d.help


def test_valid_sets_compile_and_open_test_ranges_are_not_checked():
    ir = compile_source(TOWER + "train 0..3\ntest 4..\n", "t.spec")
    assert ir.test.is_open


def test_listed_test_instance_out_of_range():
    err = _error(TOWER + "train 0..3\ntest 7, 9\n")
    (d,) = err.diagnostics
    assert d.message.startswith("test instance 7 is out of range")
    assert any("`test" in n for n in d.notes)


def test_environment_parameter_leaving_its_range():
    src = """env cartpole(length = 0.5)
task shrink {
    spec achieve hold_angle(0, 0.05, 10)
    update_env length -= 0.2
}
train 0..4
"""
    (d,) = _error(src).diagnostics
    assert d.code == "E602"
    assert "training instance 3" in d.message and "length" in d.message


def test_huge_closed_test_range_is_sampled_but_its_last_index_is_checked():
    src = """env car2d
pred ring[j] = reach((0, 0), 100000 - j)
task shrink {
    spec achieve ring[0]
    update_pred ring[j] -> ring[j + 1]
}
train 0..3
test 4..1000000
"""
    (d,) = _error(src).diagnostics
    assert d.code == "E603" and d.message.startswith("test instance ")
