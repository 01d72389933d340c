"""Issue 13: the checker as the single place of static errors, gym spaces and parameters, the
instance index, and diagnostics rendered in linear time with a cap."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from spectrl_dsl.check import check_module
from spectrl_dsl.diagnostics import Diagnostic, Span, SpecError, render_all
from spectrl_dsl.pipeline import check_module_source, check_source, compile_source
from spectrl_dsl.syntax.parser import parse


def codes(source: str) -> list[str]:
    with pytest.raises(SpecError) as info:
        check_source(source, "t.spec")
    return [d.code for d in info.value.diagnostics]


def test_issue13_check_reports_an_instance_compile_would_reject():
    src = """\
env car2d()
pred g[k] = reach((k, 0), 0.5)
task t {
    spec achieve g[2]
    update_pred g[k] -> g[k - 1]
}
train 0..4
"""
    check_module(parse(src))  # the checker proper: fine (it does not know the instances)
    with pytest.raises(SpecError) as info:
        check_source(src, "t.spec")
    d = info.value.diagnostics[0]
    assert d.code == "E601" and "training instance 3" in d.message


def test_issue13_checker_alone_reports_a_negative_constant_index():
    diags = check_module(parse("env car2d()\npred g[k] = reach((k, 0), 0.5)\n"
                               "task t { spec achieve g[0 - 1] }\n"))
    assert [d.code for d in diags] == ["E308"]


@pytest.mark.parametrize("where, text", [
    ("a spec index", "spec s[k] = achieve g\ntask t { spec s[i] }\n"),
    ("an instance index", "task t { spec achieve g }\ntrain 0..i\n"),
    ("a learn setting", "task t { spec achieve g }\nlearn { directions = 10 + i }\n"),
    ("a repeat bound", "task t { spec repeat k in 0..i { achieve g } }\n"),
])
def test_issue13_instance_index_where_it_cannot_be_used(where, text):
    with pytest.raises(SpecError) as info:
        check_module_source("env car2d()\npred g = reach((1, 1), 1)\n" + text, "t.spec")
    d = info.value.diagnostics[0]
    assert d.code == "E109" and d.message.endswith(where) and d.help


def test_issue13_instance_index_in_a_predicate_family_index_is_allowed():
    ir = compile_source("env car2d()\npred g[k] = reach((k, 0), 0.5)\n"
                        "task t { spec achieve g[i + 1] }\n")
    assert "g[1 + i]" in ir.instance_parameters()[0][0]


def test_issue13_pendulum_update_reads_another_parameter():
    compile_source("env pendulum()\npred up = reach_angle(0, 0.1)\n"
                   "task t { spec achieve up\n update_env l = l + m }\n")
    assert codes("env pendulum()\npred up = reach_angle(0, 0.1)\n"
                 "task t { spec achieve up\n update_env l = l + mass }\n") == ["E101"]


def test_issue13_gym_parameters_may_vary_with_i():
    ir = compile_source('env gym("Pendulum-v1", g = 9.81 + 0.1 * i)\n'
                        "pred top = above(0, 0.9)\ntask t { spec achieve top }\n")
    assert [p.name for p in ir.env.params if p.varies] == ["g"]


def test_issue13_gym_ids_with_a_module_part_are_not_imported():
    # Not in the registry and with a module part: the checker leaves it to training.
    check_module_source('env gym("no_such_module_13:Thing-v0", speed = 1)\n'
                        "pred top = above(7, 0.9)\ntask t { spec achieve top }\n", "t.spec")
    assert "no_such_module_13" not in sys.modules


def test_issue13_gym_discrete_observations_are_reported():
    assert codes('env gym("FrozenLake-v1")\npred top = above(0, 0.5)\n'
                 "task t { spec achieve top }\n") == ["E511"]


# ---- rendering

def _many(n: int) -> tuple[list[Diagnostic], str]:
    source = "\n".join(f"pred goal = reach(({k}, 0), 1)" for k in range(n)) + "\n"
    diags = [Diagnostic("E105", "'goal' is defined twice", Span(k + 1, 1, k + 1, 29))
             for k in range(n)]
    return diags, source


def test_issue13_render_shows_fifty_then_a_count():
    diags, source = _many(70_000)
    text = render_all(diags, source, "dup.spec")
    lines = text.splitlines()
    assert lines[-2:] == ["... and 69950 more (the first 50 are shown)",
                          "70000 errors found in dup.spec"]
    assert sum(1 for line in lines if "error[E105]" in line) == 50
    assert len(render_all(diags[:60], source, "dup.spec", max_errors=None).splitlines()) == 181


def test_issue13_render_is_linear_in_source_and_errors():
    def cost(n: int) -> float:
        diags, source = _many(n)
        start = time.perf_counter()
        render_all(diags, source, "dup.spec", max_errors=None)
        return time.perf_counter() - start
    small, large = min(cost(2000) for _ in range(3)), min(cost(16000) for _ in range(3))
    assert large < 8 * small * 3  # 8x the input; quadratic would be 64x


def test_issue13_duplicates_are_all_counted(tmp_path):
    text = ("env car2d()\ntask t { spec achieve goal }\n"
            + "pred goal = reach((1, 2), 1)\n" * 2000)
    with pytest.raises(SpecError) as info:
        check_source(text, "dup.spec")
    assert len(info.value.diagnostics) == 1999
    assert info.value.render().splitlines()[-1] == "1999 errors found in dup.spec"


@pytest.mark.parametrize("setting, shown", [("3", 3), ("all", 12), ("", 12), ("x", 12)])
def test_issue13_cli_max_errors(tmp_path, setting, shown):
    path = tmp_path / "dup.spec"
    path.write_text("env car2d()\ntask t { spec achieve goal }\n"
                    + "pred goal = reach((1, 2), 1)\n" * 13)
    env = dict(os.environ, SPECTRL_MAX_ERRORS=setting)
    out = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.spectrlc", "check", str(path)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 1
    assert out.stderr.count("error[E105]") == shown
    assert "Traceback" not in out.stderr
    assert ("more (the first" in out.stderr) == (shown < 12)
