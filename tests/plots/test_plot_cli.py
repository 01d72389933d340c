"""``spectrl plot``: each figure from a tiny trained artifact; bad input exits 1 or 2."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

from spectrl_dsl.cli.common import run  # noqa: E402
from spectrl_dsl.cli.plot_cmd import plot_command  # noqa: E402
from spectrl_dsl.generator.artifact import ArtifactError  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    from spectrl_dsl.generator.generator import train_to_artifact
    from spectrl_dsl.pipeline import compile_file

    ir = compile_file(EXAMPLES / "reach_init.spec")
    path = tmp_path_factory.mktemp("plot") / "reach_init.genrl"
    train_to_artifact(ir, path, overrides={"iterations": 3, "kappa_iterations": 3,
                                           "rollouts": 20, "edge_rollouts": 20}, seed=0)
    return path


def _plot(args, capsys):
    code = run(plot_command, [str(a) for a in args], prog_name="spectrl plot",
               user_errors=(ArtifactError,))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("kind", ["trajectories", "success", "curves"])
def test_each_kind_writes_an_image(artifact, kind, tmp_path, capsys):
    out = tmp_path / f"{kind}.png"
    code, stdout, err = _plot([artifact, "--instances", "0..9", "--kind", kind, "--rollouts", "5",
                               "-o", out], capsys)
    assert code == 0, err
    assert stdout.strip() == f"wrote {out}"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_default_output_and_instances(artifact, capsys):
    code, stdout, err = _plot([artifact, "--rollouts", "2"], capsys)
    assert code == 0, err
    default = artifact.with_name("reach_init-trajectories.png")
    assert default.exists()


def test_bad_input(artifact, tmp_path, capsys):
    code, _, err = _plot([artifact, "--instances", "6.."], capsys)
    assert code == 2 and "closed range" in err
    code, _, err = _plot([artifact, "-o", tmp_path / "x.txt"], capsys)
    assert code == 2 and "suffix" in err
    code, _, err = _plot([tmp_path / "missing.genrl"], capsys)
    assert code == 1 and "no such file" in err
    (tmp_path / "junk.genrl").write_text("not an artifact")
    code, _, err = _plot([tmp_path / "junk.genrl"], capsys)
    assert code == 1 and "not a policy-generator artifact" in err
