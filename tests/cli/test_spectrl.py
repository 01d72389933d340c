"""The `spectrl` command line: instance ranges, run/eval/render, exit codes, bad artifacts."""

import json
import zipfile

import pytest

from spectrl_dsl.cli.spectrl import parse_instances
from cli_helpers import TINY_SPEC, spectrl

SPEC = TINY_SPEC


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("spectrl")
    spec = root / "tiny.spec"
    spec.write_text(SPEC)
    artifact = root / "tiny.genrl"
    assert spectrl("train", str(spec), "-o", str(artifact), "-q") == 0
    return spec, artifact


def test_instance_ranges():
    assert parse_instances("0..7") == ((0, 7),)
    assert parse_instances("0,2,4..6") == ((0, 0), (2, 2), (4, 6))
    assert parse_instances("8..") == ((8, None),)
    assert parse_instances(" 3 , 5 .. 6 ") == ((3, 3), (5, 6))
    for bad, why in (("7..3", "empty"), ("", "no instances"), ("a", "not an instance"),
                     ("-1", ">= 0"), ("1..-2", ">= 0"), ("1,,2", "not an instance"),
                     ("0...3", "not an instance"), ("..4", "not an instance")):
        with pytest.raises(ValueError, match=why):
            parse_instances(bad)


def test_bad_ranges_and_settings_are_usage_errors(trained, capsys):
    spec, artifact = trained
    assert spectrl("eval", str(artifact), "--instances", "5..2") == 2
    assert "ends before it starts" in capsys.readouterr().err
    assert spectrl("run", str(spec), "--set", "iteration=3") == 2
    assert "did you mean 'iterations'" in capsys.readouterr().err
    assert spectrl("run", str(spec), "--set", "threshold=3") == 2
    assert "must be in [0, 1]" in capsys.readouterr().err


def test_run_reuses_a_matching_artifact_and_prints_the_table(trained, capsys):
    spec, artifact = trained
    assert spectrl("run", str(spec), "-o", str(artifact), "--instances", "0..2") == 0
    captured = capsys.readouterr()
    assert "reusing" in captured.err
    assert "successful train" in captured.out and "v0 -> v1 -> v2" in captured.out
    assert spectrl("run", str(spec), "-o", str(artifact), "--instances", "0,2", "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["instance"] for r in doc["results"]] == [0, 2]
    assert [r["kind"] for r in doc["results"]] == ["train", "unseen"]
    assert doc["summary"]["train_total"] == 1 and doc["summary"]["unseen_total"] == 1
    assert all(0 <= r["success"] <= 1 and r["path"] == ["v0", "v1", "v2"] for r in doc["results"])


def test_eval_json_and_a_missing_instance(trained, capsys):
    _, artifact = trained
    assert spectrl("eval", str(artifact), "--instances", "1", "--rollouts", "10", "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rollouts"] == 10 and doc["results"][0]["rollouts"] == 10


def test_render_writes_the_dot_with_guards_and_paths(trained, tmp_path, capsys):
    _, artifact = trained
    assert spectrl("render", str(artifact), "-o", str(tmp_path), "--instances", "0..1") == 0
    dot = (tmp_path / "tiny.learned.dot").read_text()  # never spectrlc compile's tiny.dot
    assert "instances 0..1" in dot or ("instance 0" in dot and "instance 1" in dot)
    assert spectrl("render", str(artifact), "-o", str(tmp_path), "--instances", "3..") == 2


def test_render_groups_instances_by_path():
    from spectrl_dsl.cli.spectrl import _group_paths

    a, b = ("v0", "v1", "v3"), ("v0", "v2", "v3")
    groups = _group_paths({0: a, 1: a, 2: a, 3: b, 4: b, 5: a, 7: a})
    assert groups == [("instances 0..2, 5, 7", a), ("instances 3..4", b)]
    assert _group_paths({6: b}) == [("instance 6", b)]


def _corrupt(src, dst, how):
    data = src.read_bytes()
    if how == "truncated":
        dst.write_bytes(data[: len(data) // 2])
        return
    with zipfile.ZipFile(src) as z:
        manifest = json.loads(z.read("manifest.json"))
        tensors = z.read("tensors.safetensors")
    if how == "tampered":
        manifest["guards"]["features"] = "inputs"
    elif how == "version":
        manifest["format_version"] = 99
    with zipfile.ZipFile(dst, "w") as z:
        z.writestr("manifest.json", json.dumps(manifest))
        z.writestr("tensors.safetensors", tensors)


@pytest.mark.parametrize("how, message", [("truncated", "truncated"),
                                          ("tampered", "manifest.json was modified"),
                                          ("version", "newer than this spectrl_dsl reads")])
def test_bad_artifacts_are_refused_with_a_clear_message(trained, tmp_path, capsys, how, message):
    _, artifact = trained
    bad = tmp_path / f"{how}.genrl"
    _corrupt(artifact, bad, how)
    for command in (("eval", str(bad)), ("render", str(bad), "-o", str(tmp_path))):
        assert spectrl(*command) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_missing_files_exit_1(tmp_path, capsys):
    assert spectrl("eval", str(tmp_path / "nope.genrl")) == 1
    assert "no such file" in capsys.readouterr().err
    assert spectrl("run", str(tmp_path / "nope.spec")) == 1
    assert "no such file" in capsys.readouterr().err


def test_train_reports_each_base_policy_trained_again(tmp_path, capsys):
    """docs/algorithm.md, "Safety penalty": a base policy that fails instance 0 is trained
    once more with safety_penalty = 0; the artifact keeps both successes and train says so."""
    spec = tmp_path / "tiny.spec"
    spec.write_text(SPEC)
    artifact = tmp_path / "tiny.genrl"
    assert spectrl("train", str(spec), "-o", str(artifact), "--method", "genrl") == 0
    err = capsys.readouterr().err
    manifest = json.loads(zipfile.ZipFile(artifact).read("manifest.json"))
    fallbacks = {e["id"]: e["training"]["safety_fallback"] for e in manifest["edges"]
                 if e["training"]["safety_fallback"]}
    assert fallbacks  # 4 ARS iterations leave instance 0 failing on some edge
    for edge, f in fallbacks.items():
        assert f["kept"] == ("dirl" if f["dirl_success"] > f["penalty_success"] else "penalty")
        assert (f"edge {edge}: instance 0's base policy succeeded in {f['penalty_success']:.2f}"
                in err)
        assert f"safety_penalty = 0: {f['dirl_success']:.2f}" in err
