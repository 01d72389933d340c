"""`spectrl run/train --method`: baselines from the same .spec, artifact names, reuse, errors."""

import json

import pytest

from spectrl_dsl.generator.artifact import read_artifact
from cli_helpers import spectrl

SPEC = """env car2d
pred a = reach((2, 0), 1)
task tiny {
    init normal((0, 0), 0.3)
    spec achieve a
    update_init shift (0.2, 0)
}
train 0..1
test 2..3
learn { iterations = 3  kappa_iterations = 2  edge_rollouts = 20  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 30 }
"""


@pytest.fixture()
def spec(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "tiny.spec"
    path.write_text(SPEC)
    return path


def test_run_with_a_baseline_writes_build_stem_method_and_evaluates(spec, capsys):
    assert spectrl("run", str(spec), "--method", "base2", "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["artifact"] == "build/tiny.base2.genrl"
    assert doc["training"]["trained"] and doc["training"]["method"] == "base2"
    assert doc["summary"]["train_total"] == 2 and doc["summary"]["unseen_total"] == 2
    manifest, _ = read_artifact(spec.parent / "build/tiny.base2.genrl")
    assert manifest["method"] == "base2"
    assert not (spec.parent / "build/tiny.genrl").exists()


def test_reuse_keys_on_the_method(spec, capsys):
    assert spectrl("run", str(spec), "--method", "base1", "--json", "-q") == 0
    assert json.loads(capsys.readouterr().out)["training"]["trained"]
    assert spectrl("run", str(spec), "--method", "base1", "--json", "-q") == 0
    assert not json.loads(capsys.readouterr().out)["training"]["trained"]   # reused
    # a GenRL artifact at the same path is not a base3 artifact: trained again
    out = "same.genrl"
    assert spectrl("train", str(spec), "-o", out, "-q") == 0
    assert spectrl("run", str(spec), "-o", out, "--method", "base3", "--json", "-q") == 1
    assert "--force" in capsys.readouterr().err    # another method's artifact is not overwritten
    assert spectrl("run", str(spec), "-o", out, "--method", "base3", "--force", "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["training"]["trained"] and doc["training"]["method"] == "base3"
    assert read_artifact(spec.parent / out)[0]["method"] == "base3"
    # and the default (genrl-ir) run does not reuse the base3 artifact either
    assert spectrl("run", str(spec), "-o", out, "--force", "--json", "-q") == 0
    assert json.loads(capsys.readouterr().out)["training"]["method"] == "genrl-ir"
    assert read_artifact(spec.parent / out)[0]["method"] == "genrl-ir"
    # nor does the paper's GenRL reuse the genrl-ir artifact; its manifest names no method
    assert spectrl("run", str(spec), "-o", out, "--method", "genrl", "--force", "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["training"]["trained"] and doc["training"]["method"] == "genrl"
    assert "method" not in read_artifact(spec.parent / out)[0]


def test_default_method_is_genrl_ir_and_the_paper_method_gets_its_own_artifact(spec, capsys):
    assert spectrl("run", str(spec), "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["artifact"] == "build/tiny.genrl" and doc["training"]["method"] == "genrl-ir"
    assert spectrl("run", str(spec), "--method", "genrl", "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["artifact"] == "build/tiny.genrl.genrl" and doc["training"]["method"] == "genrl"
    assert doc["training"]["kappa_templates"] == {"v0->v1": "full"}
    assert spectrl("run", str(spec), "--method", "genrl", "--set", "kappa_template=io_biases",
                   "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    templates, fallback = doc["training"]["kappa_templates"], doc["training"]["template_fallback"]
    assert templates == {"v0->v1": "io_biases"} or fallback["v0->v1"]["requested"] == "io_biases"
    assert spectrl("run", str(spec), "-q") == 0
    text = capsys.readouterr().out
    assert "method genrl-ir, policies observe goal vector" in text


def test_train_method_json(spec, capsys):
    assert spectrl("train", str(spec), "--method", "base3", "--json", "-q") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["artifact"] == "build/tiny.base3.genrl" and doc["method"] == "base3"
    assert read_artifact(spec.parent / doc["artifact"])[0]["policy_input"] == \
        {"instance_index": {"scale": 1.0}}


def test_unknown_method_is_a_usage_error(spec, capsys):
    assert spectrl("run", str(spec), "--method", "base4") == 2
    err = capsys.readouterr().err
    assert "base4" in err and "genrl" in err and "base3" in err
    assert spectrl("train", str(spec), "--method", "GenRL") == 2


def test_resume_is_for_genrl_only(spec, capsys):
    assert spectrl("train", str(spec), "--method", "base2", "--resume") == 2
    assert "--resume" in capsys.readouterr().err
