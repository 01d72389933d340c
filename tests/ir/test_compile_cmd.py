"""``spectrlc compile`` through click's CliRunner."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from spectrl_dsl.cli.compile_cmd import compile_command
from spectrl_dsl.diagnostics import SpecError

ROOT = Path(__file__).parents[2]
TOWER = ROOT / "examples" / "tower.spec"


def test_compile_writes_ir_and_dot_and_prints_a_summary(tmp_path):
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path),
                                                  "--emit", "ir,dot"])
    assert result.exit_code == 0, result.output
    assert "3 vertices, 2 edges, 1 path from v0 to v2" in result.output
    assert "source[7 - i] = inside(box((2, 14 - 2*i), (4, 16 - 2*i)))" in result.output
    data = json.loads((tmp_path / "tower.ir.json").read_text())
    assert data["format"] == "spectrl-ir"
    assert "digraph" in (tmp_path / "tower.dot").read_text()
    assert not (tmp_path / "tower.svg").exists()


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed")
def test_compile_renders_svg_with_graphviz(tmp_path):
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path),
                                                  "--emit", "svg"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "tower.svg").read_text().lstrip().startswith("<?xml")


def test_without_graphviz_a_note_and_exit_zero(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "apt-get install graphviz" in result.output and "dot -Tsvg" in result.output
    assert (tmp_path / "tower.dot").exists()


def test_instance_labels_are_concrete(tmp_path):
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path),
                                                  "--emit", "dot", "--instance", "2"])
    assert result.exit_code == 0, result.output
    dot = (tmp_path / "tower.dot").read_text()
    assert "inside(box((2, 10), (4, 12)))" in dot and "instance 2" in dot


def test_dump_ast_and_dump_ir(tmp_path):
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path),
                                                  "--emit", "ir", "--dump-ast", "--dump-ir"])
    assert result.exit_code == 0, result.output
    assert "Module" in result.output and "PredRewrite" in result.output
    assert "edges (2), paths 1" in result.output


def test_bad_flag_values_are_usage_errors(tmp_path):
    for args in (["--emit", "pdf"], ["--instance", "-1"], ["--emit", ""]):
        result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path), *args])
        assert result.exit_code == 2, (args, result.output)


def test_spec_errors_propagate(tmp_path):
    bad = tmp_path / "bad.spec"
    bad.write_text("env car2d\ntask t { spec achieve nowhere }\n")
    result = CliRunner().invoke(compile_command, [str(bad), "-o", str(tmp_path)])
    assert isinstance(result.exception, SpecError)
    result = CliRunner().invoke(compile_command, [str(TOWER), "-o", str(tmp_path),
                                                  "--instance", "9"])
    assert isinstance(result.exception, SpecError)
    assert result.exception.diagnostics[0].code == "E601"


def test_registered_in_spectrlc(tmp_path):
    from spectrl_dsl.cli.spectrlc import cli

    result = CliRunner().invoke(cli, ["compile", str(TOWER), "-o", str(tmp_path), "--emit",
                                      "ir"])
    assert result.exit_code == 0, result.output
