"""Issue 12, items 4-6: progress off a terminal, eval of instances that do not exist, an
artifact given to `run`, render's own file names, colours and title, plot's formats,
`--dump-ir` alone on stdout."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from spectrl_dsl.cli.progress import ProgressUI, progress_mode
from spectrl_dsl.cli.spectrl import cli
from cli_helpers import spectrl

ROOT = Path(__file__).parents[2]

_LEARN = ("learn { iterations = 3  kappa_iterations = 2  edge_rollouts = 20  train_rollouts = 2\n"
          "        directions = 4  top_directions = 2  hidden = 6  rollouts = 20 }\n")

#: Instances 0..2 exist; instance 3 would need g[-1].
FINITE = """env car2d
const h = 2
pred g[j] = reach((2, j), 1)
task fin {
    init normal((0, 0), 0.3)
    spec achieve g[h]
    update_pred g[j] -> g[j - 1]
}
train 0..1
test 2..2
""" + _LEARN

#: Two paths: a guard at v0 (trained with --method genrl: at these tiny settings genrl-ir's
#: goal frame does not reach v1).
CHOICE = """env car2d
pred a = reach((2, 1), 1)
pred b = reach((2, -1), 1)
pred c = reach((4, 0), 1)
task two {
    init normal((0, 0), 0.3)
    spec (achieve a or achieve b); achieve c
    update_init shift (0.1, 0)
}
train 0..1
test 2..3
""" + _LEARN


@pytest.fixture(scope="module")
def finite(tmp_path_factory):
    root = tmp_path_factory.mktemp("finite")
    spec = root / "fin.spec"
    spec.write_text(FINITE)
    artifact = root / "fin.genrl"
    assert spectrl("train", str(spec), "-o", str(artifact), "-q") == 0
    return spec, artifact


@pytest.fixture(scope="module")
def choice(tmp_path_factory):
    root = tmp_path_factory.mktemp("choice")
    spec = root / "two.spec"
    spec.write_text(CHOICE)
    return spec, root / "two.genrl"


# ------------------------------------------------------------------ eval: instances that exist


def test_issue12_open_range_beyond_the_last_instance_is_an_error(finite, capsys):
    _, artifact = finite
    assert spectrl("eval", str(artifact), "--instances", "5..") == 1
    captured = capsys.readouterr()
    assert "tried" not in captured.out
    assert "fin has no instance in 5..: instance 5 does not exist" in captured.err
    assert "its instances are 0..2" in captured.err and "Traceback" not in captured.err


def test_issue12_open_range_ends_at_the_last_instance_without_a_row(finite, capsys):
    _, artifact = finite
    assert spectrl("eval", str(artifact), "--instances", "2..", "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["instance"] for r in doc["results"]] == [2]
    assert doc["summary"]["unseen_total"] == 1 and "missing" not in doc["summary"]


def test_issue12_closed_range_counts_only_existing_instances(finite, capsys):
    _, artifact = finite
    assert spectrl("eval", str(artifact), "--instances", "1..4") == 1
    out = capsys.readouterr().out
    assert "(of 1 tried); no such instance: 3..4" in out
    assert spectrl("eval", str(artifact), "--instances", "1..4", "--json") == 1
    summary = json.loads(capsys.readouterr().out)["summary"]
    assert summary["missing"] == [3, 4] and summary["unseen_total"] == 1


def test_issue12_run_on_an_artifact_points_to_eval(finite, capsys):
    _, artifact = finite
    assert spectrl("run", str(artifact)) == 1
    err = capsys.readouterr().err
    assert "is a policy-generator artifact, not a .spec file" in err
    assert f"spectrl eval {artifact}" in err and "UTF-8" not in err


# ------------------------------------------------------------------ guards, progress


def test_issue12_run_prints_the_guard_once(choice, capsys):
    spec, artifact = choice
    assert spectrl("run", str(spec), "-o", str(artifact), "--instances", "0..2",
                   "--method", "genrl") == 0
    captured = capsys.readouterr()
    assert (captured.out + captured.err).count("guard at v0") == 1, captured
    assert "guards guards" not in captured.err


def test_issue12_plain_progress_lines_off_a_terminal(choice, capsys, monkeypatch):
    spec, _ = choice
    monkeypatch.setenv("SPECTRL_PROGRESS_INTERVAL", "0")
    out = spec.parent / "plain.genrl"
    assert spectrl("run", str(spec), "-o", str(out), "--instances", "0..2",
                   "--method", "genrl") == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("progress [")]
    assert any("kappa v0->v1" in line for line in lines), err
    assert any("evaluate 2/3" in line for line in lines), err  # a closed range: its total
    assert not any("/?" in line or "guards guards" in line for line in lines)
    assert spectrl("eval", str(out), "--instances", "0..2", "-q") == 0
    assert "progress [" not in capsys.readouterr().err


def test_issue12_plain_progress_is_periodic_and_has_an_eta(monkeypatch):
    from spectrl_dsl.learn.genrl import ProgressEvent

    assert progress_mode(True) is None
    assert progress_mode(False, io.StringIO()) == "plain"
    monkeypatch.setenv("SPECTRL_PROGRESS_INTERVAL", "0")
    stream = io.StringIO()
    with ProgressUI("plain", stream) as ui:
        ui(ProgressEvent("start", "guards", "guards", total=1))
        ui(ProgressEvent("advance", "guards", "guards", total=1))
        ui(ProgressEvent("start", "kappa", "v0->v1", total=4))
        ui(ProgressEvent("advance", "kappa", "v0->v1", total=4, info={"reward": 0.5}))
    text = stream.getvalue()
    assert "guards 1/1" in text and "guards guards" not in text
    assert "kappa v0->v1 1/4, eta " in text and "reward 0.500" in text
    monkeypatch.delenv("SPECTRL_PROGRESS_INTERVAL")
    stream = io.StringIO()
    with ProgressUI("plain", stream) as ui:  # a fast run: nothing within the 10 s interval
        ui(ProgressEvent("start", "kappa", "v0->v1", total=4))
        ui(ProgressEvent("advance", "kappa", "v0->v1", total=4, info={"reward": 0.5}))
    assert stream.getvalue() == ""


# ------------------------------------------------------------------ render


def test_issue12_render_keeps_compile_outputs_and_colours_like_plot(choice, tmp_path, capsys):
    from spectrl_dsl.cli.compile_cmd import compile_command
    from spectrl_dsl.plots import TRAIN_COLOR, UNSEEN_COLOR

    spec, artifact = choice
    if not artifact.exists():
        assert spectrl("train", str(spec), "-o", str(artifact), "-q", "--method", "genrl") == 0
    result = CliRunner().invoke(compile_command, [str(spec), "-o", str(tmp_path),
                                                  "--emit", "dot"])
    assert result.exit_code == 0, result.output
    compiled = (tmp_path / "two.dot").read_text()
    assert spectrl("render", str(artifact), "-o", str(tmp_path), "--instances", "0..3") == 0
    assert (tmp_path / "two.dot").read_text() == compiled
    dot = (tmp_path / "two.learned.dot").read_text()
    assert "learned guards and paths" in dot and "training instance" in dot
    assert TRAIN_COLOR in dot and UNSEEN_COLOR in dot
    assert "unseen instance" in dot
    capsys.readouterr()


def test_issue12_render_title_without_guards(finite, tmp_path):
    _, artifact = finite
    assert spectrl("render", str(artifact), "-o", str(tmp_path)) == 0
    dot = (tmp_path / "fin.learned.dot").read_text()
    assert "learned guards" not in dot and "no guards" in dot


def test_issue12_render_help_offers_no_open_range():
    result = CliRunner().invoke(cli, ["render", "--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    assert "8.." not in text and "max_failures" not in text
    assert "Default: the training instances" in text and "STEM.learned" in text


# ------------------------------------------------------------------ plot, compile --dump-ir


def test_issue12_plot_writes_jpeg_as_documented(finite, tmp_path, capsys):
    _, artifact = finite
    out = tmp_path / "x.jpg"
    assert spectrl("plot", str(artifact), "--kind", "curves", "-o", str(out)) == 0
    assert out.read_bytes()[:2] == b"\xff\xd8"
    assert spectrl("plot", str(artifact), "-o", str(tmp_path / "x.gif")) == 2
    assert ".jpg" in capsys.readouterr().err
    assert "`.jpg`" in (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")


def test_issue12_dump_ir_is_all_of_stdout(tmp_path):
    from spectrl_dsl.cli.compile_cmd import compile_command

    result = CliRunner().invoke(compile_command, [str(ROOT / "examples" / "tower.spec"),
                                                  "-o", str(tmp_path), "--emit", "ir",
                                                  "--dump-ir"])
    assert result.exit_code == 0, result.output
    assert "edges (2), paths 1" in result.stdout
    assert "3 vertices, 2 edges" not in result.stdout and "wrote " not in result.stdout
    assert "3 vertices, 2 edges, 1 path from v0 to v2" in result.stderr
