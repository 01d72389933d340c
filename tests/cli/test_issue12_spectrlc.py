"""Issue 12, items 7-8: `spectrlc check -` and `--format json`, `spectrlc explain`, the Pygments
lexer, and "check ok" meaning that compile succeeds and training starts."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.pipeline import check_source, compile_source

ROOT = Path(__file__).parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.spec"))

MISSPELLED_ENV = ('env gym("MountainCarContinuous-v0", powr = 0.0035)\n'
                  "pred top = above(0, 0.45)\ntask climb {\n    spec achieve top\n}\n")
MISSPELLED_UPDATE = ('env gym("MountainCarContinuous-v0", power = 0.0035)\n'
                     "pred top = above(0, 0.45)\ntask climb {\n    spec achieve top\n"
                     "    update_env powr += 0.0005\n}\n")


class _Done:
    def __init__(self, done: subprocess.CompletedProcess):
        self.exit_code, self.stdout, self.stderr = done.returncode, done.stdout, done.stderr


def spectrlc(*args, stdin: str | None = None) -> _Done:
    """``spectrlc ARGS`` as a user runs it: its exit status, stdout and stderr apart."""
    return _Done(subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrlc",
                                 *args], input=stdin or "", capture_output=True, text=True,
                                timeout=120))


# ------------------------------------------------------------------ check - and --format json


def test_issue12_check_reads_stdin_as_stdin():
    result = spectrlc("check", "-", stdin=MISSPELLED_ENV)
    assert result.exit_code == 1
    assert "<stdin>:1:37: error[E504]" in result.stderr and "did you mean 'power'" in result.stderr
    good = (ROOT / "examples" / "choice.spec").read_text(encoding="utf-8")
    result = spectrlc("check", "-", stdin=good)
    assert result.exit_code == 0 and result.stdout == "<stdin>: ok\n"
    assert spectrlc("check", "-", "-", stdin=good).exit_code == 2


def test_issue12_check_format_json_one_object_per_diagnostic(tmp_path):
    bad = tmp_path / "two.spec"
    bad.write_text("env car2d\ntask t {\n    spec achieve sourse; achieve targt\n}\n")
    result = spectrlc("check", "--format", "json", str(bad), "-", stdin=MISSPELLED_UPDATE)
    assert result.exit_code == 1
    docs = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(d["file"], d["code"]) for d in docs] == [(str(bad), "E103"), (str(bad), "E103"),
                                                     ("<stdin>", "E504")]
    first = docs[0]
    assert set(first) == {"file", "range", "code", "severity", "message", "help", "notes"}
    assert first["range"] == {"start": {"line": 3, "column": 18},
                              "end": {"line": 3, "column": 24}}
    assert first["severity"] == "error" and first["message"] == "unknown predicate 'sourse'"
    assert docs[2]["range"]["start"] == {"line": 5, "column": 5}
    assert "did you mean 'power'" in docs[2]["help"]
    missing = spectrlc("check", "--format", "json", str(tmp_path / "none.spec"))
    doc = json.loads(missing.stdout)
    assert doc["code"] == "E004" and doc["range"] is None and missing.exit_code == 1
    ok = spectrlc("check", "--format", "json", str(EXAMPLES[0]))
    assert ok.exit_code == 0 and ok.stdout == ""


# ------------------------------------------------------------------ explain


def test_issue12_explain_prints_the_catalogue_entry():
    result = spectrlc("explain", "E103")
    assert result.exit_code == 0
    assert result.stdout.startswith("### E103: unknown predicate\n")
    assert "did you mean 'source'?" in result.stdout and "### E104" not in result.stdout
    # A spec comment inside the entry's example is not a heading: E512's example has one.
    assert "max_speed += 0.01" in spectrlc("explain", "e512").stdout
    assert "overflow" in spectrlc("explain", "E604").stdout  # a table row of the E6xx codes


@pytest.mark.parametrize("code", ["E999", "X1", "E19", ""])
def test_issue12_explain_unknown_code_exits_1(code):
    result = spectrlc("explain", code)
    assert result.exit_code == 1 and result.stderr.startswith("error: no diagnostic code")


def test_issue12_the_catalogue_ships_in_the_wheel():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    include = project["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert include["docs/diagnostics.md"] == "spectrl_dsl/docs/diagnostics.md"
    from spectrl_dsl import explain

    first = explain._locations()[0]
    assert str(first).endswith("spectrl_dsl/docs/diagnostics.md")  # where the wheel puts it


# ------------------------------------------------------------------ the Pygments lexer


def test_issue12_lexer_highlights_every_example_without_errors():
    from pygments.token import Error, Keyword, Name, Number

    from spectrl_dsl.highlight import SpectrlLexer

    for path in EXAMPLES:
        tokens = list(SpectrlLexer().get_tokens(path.read_text(encoding="utf-8")))
        bad = [v for t, v in tokens if t in Error]
        assert not bad, (path.name, bad[:5])
    tokens = list(SpectrlLexer().get_tokens("train 0..7\npred g[j] = reach((1, 2.5), 1)\n"))
    assert (Keyword.Declaration, "train") in tokens and (Number, "0") in tokens
    assert (Number, "7") in tokens and (Number, "2.5") in tokens
    assert (Name.Builtin, "reach") in tokens


def test_issue12_lexer_is_a_pygments_entry_point():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    target = project["project"]["entry-points"]["pygments.lexers"]["spectrl"]
    module, _, name = target.partition(":")
    import importlib

    from spectrl_dsl.highlight import SpectrlLexer

    assert getattr(importlib.import_module(module), name) is SpectrlLexer
    from importlib.metadata import entry_points

    if not any(ep.name == "spectrl" for ep in entry_points(group="pygments.lexers")):
        pytest.skip("the installed spectrl_dsl predates the entry point (reinstall it)")
    from pygments.lexers import get_lexer_by_name, get_lexer_for_filename

    assert get_lexer_by_name("spectrl").name == "SPECTRL"
    assert get_lexer_for_filename("tower.spec").name == "SPECTRL"


# ------------------------------------------------------------------ check ok => compile ok


CRAFTED = {
    "misspelled_env_parameter": MISSPELLED_ENV,
    "misspelled_update_env": MISSPELLED_UPDATE,
    "instance_out_of_range": ("env arm2link(l1 = 10, l2 = 10)\n"
                              "pred block[j] = inside(box((2, 2 * j), (4, 2 * j + 2)))\n"
                              "task destack {\n    spec achieve block[3]\n"
                              "    update_pred block[j] -> block[j - 1]\n}\n"),
    "overflowing_environment": ("env cartpole(length = 1e300)\npred up = hold_angle(0, 0.2, 5)\n"
                                "task t {\n    spec achieve up\n}\n"),
    "mass_leaves_range": ("env cartpole(length = 0.5)\ntask shrink {\n"
                          "    spec achieve hold_angle(0, 0.05, 10)\n"
                          "    update_env length -= 0.2\n}\n"),
    "good": ("env car2d\npred a = reach((2, 0), 1)\ntask t {\n    init normal((0, 0), 0.3)\n"
             "    spec achieve a\n"
             "    update_init shift (0.2, 0)\n}\ntrain 0..1\ntest 2..\n"),
}


def _training_starts(ir) -> bool:
    # What `spectrl run` checks before training (cli/spectrl.py): the environment probe.
    from itertools import islice

    from spectrl_dsl.generator.validate import environment_problem

    return environment_problem(ir, tuple(islice(iter(ir.train), 8)),
                               int(ir.learn["horizon"])) is None


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_issue12_every_example_checks_and_compiles(path):
    source = path.read_text(encoding="utf-8")
    check_source(source, path.name)
    assert _training_starts(compile_source(source, path.name))


@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_issue12_check_ok_iff_compile_and_training_start(name):
    source = CRAFTED[name]
    try:
        check_source(source, f"{name}.spec")
        checked = True
    except SpecError:
        checked = False
    try:
        ir = compile_source(source, f"{name}.spec")
        compiled = _training_starts(ir)
    except SpecError:
        compiled = False
    assert checked == compiled == (name == "good")


def test_issue12_spectrlc_check_reports_the_misspelled_gym_parameters(tmp_path):
    for name in ("misspelled_env_parameter", "misspelled_update_env", "overflowing_environment"):
        spec = tmp_path / f"{name}.spec"
        spec.write_text(CRAFTED[name])
        done = subprocess.run([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrlc", "check",
                               str(spec)], capture_output=True, text=True, timeout=120)
        assert done.returncode == 1, done.stderr
        assert "error[E504]" in done.stderr or "error[E513]" in done.stderr
        assert "Traceback" not in done.stderr
