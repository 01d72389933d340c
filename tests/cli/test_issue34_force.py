"""``-o`` never silently replaces what is not its own (issue 34): ``spectrl run other.spec -o
build/keep.genrl`` over another spec's artifact overwrote it. Now an existing ``-o`` file that
is not an artifact of the same spec, method and settings is refused before any training, exit
1, naming the file and ``--force``; ``--force`` overwrites it. ``export`` and ``plot`` never
write over an artifact."""

import json

import pytest

from cli_helpers import TINY_SPEC, spectrl  # noqa: I001 - tests/ on sys.path (conftest)

OTHER_SPEC = TINY_SPEC.replace("task tiny", "task other").replace("(2, 2), 1", "(2, 2), 1.2")


@pytest.fixture
def specs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.spec").write_text(TINY_SPEC)
    (tmp_path / "b.spec").write_text(OTHER_SPEC)
    return tmp_path


def _spec_name(path) -> str:
    from spectrl_dsl.generator.artifact import read_artifact

    manifest, _ = read_artifact(path)
    return manifest["spec"]["filename"]


def _only_0(command: str) -> list[str]:
    """``run`` evaluates instance 0 only (fast); ``train`` evaluates nothing."""
    return ["--instances", "0"] if command == "run" else []


def _train_a(capsys) -> bytes:
    assert spectrl("train", "a.spec", "-o", "keep.genrl", "-q") == 0
    capsys.readouterr()
    with open("keep.genrl", "rb") as handle:
        return handle.read()


@pytest.mark.parametrize("command", ["run", "train"])
def test_another_specs_artifact_is_refused_then_forced(command, specs, capsys):
    before = _train_a(capsys)
    assert spectrl(command, "b.spec", "-o", "keep.genrl", *_only_0(command)) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: keep.genrl ") and "another spec (a.spec)" in err, err
    assert "--force overwrites" in err and "Traceback" not in err and "trained" not in err
    assert (specs / "keep.genrl").read_bytes() == before
    assert not (specs / "keep.genrl.ckpt").exists()
    assert spectrl(command, "b.spec", "-o", "keep.genrl", "--force", *_only_0(command),
                   "-q") == 0
    assert _spec_name(specs / "keep.genrl") == "b.spec"


def test_other_settings_method_or_seed_are_refused(specs, capsys):
    before = _train_a(capsys)
    for extra, says in ((["--set", "iterations=5"], "iterations = 4 (this run: 5)"),
                        (["--seed", "3"], "seed = 0 (this run: 3)"),
                        (["--method", "genrl"], "method genrl-ir (this run: genrl)")):
        assert spectrl("train", "a.spec", "-o", "keep.genrl", *extra) == 1
        err = capsys.readouterr().err
        assert says in err and "--force" in err, err
        assert (specs / "keep.genrl").read_bytes() == before


def test_the_same_spec_and_settings_are_reused_or_overwritten_as_before(specs, capsys):
    before = _train_a(capsys)
    assert spectrl("run", "a.spec", "-o", "keep.genrl", "--instances", "0") == 0
    assert "reusing keep.genrl" in capsys.readouterr().err
    assert spectrl("train", "a.spec", "-o", "keep.genrl", "-q") == 0
    assert (specs / "keep.genrl").read_bytes() == before   # the same training, written again


@pytest.mark.parametrize("content", [b"my notes\n", b"PK\x03\x04 not a zip"])
def test_a_file_that_is_no_artifact_is_refused(content, specs, capsys):
    (specs / "notes.genrl").write_bytes(content)
    for command in ("run", "train"):
        assert spectrl(command, "a.spec", "-o", "notes.genrl", *_only_0(command)) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: notes.genrl is not a policy-generator artifact"), err
        assert "--force overwrites" in err and "Traceback" not in err
        assert (specs / "notes.genrl").read_bytes() == content
    assert spectrl("train", "a.spec", "-o", "notes.genrl", "--force", "-q") == 0
    assert _spec_name(specs / "notes.genrl") == "a.spec"


def test_an_empty_file_or_a_new_one_is_written(specs, capsys):
    (specs / "empty.genrl").write_bytes(b"")
    assert spectrl("train", "a.spec", "-o", "empty.genrl", "-q") == 0
    assert spectrl("train", "a.spec", "-o", "new.genrl", "--json", "-q") == 0
    assert json.loads(capsys.readouterr().out)["artifact"] == "new.genrl"
    assert _spec_name(specs / "empty.genrl") == _spec_name(specs / "new.genrl") == "a.spec"


def test_the_default_path_is_not_guarded(specs, capsys):
    assert spectrl("train", "a.spec", "-q") == 0
    (specs / "a.spec").write_text(OTHER_SPEC)   # edited: build/a.genrl is of its old text
    assert spectrl("run", "a.spec", "--instances", "0", "-q") == 0, capsys.readouterr().err
    from spectrl_dsl.generator.artifact import read_artifact

    manifest, _ = read_artifact(specs / "build" / "a.genrl")
    assert manifest["spec"]["source"] == OTHER_SPEC


@pytest.mark.parametrize("command", [["export", "keep.genrl", "--instance", "0", "-o"],
                                     ["plot", "keep.genrl", "--kind", "curves", "-o"]])
def test_export_and_plot_never_write_over_an_artifact(command, specs, capsys):
    before = _train_a(capsys)
    (specs / "keep.png").write_bytes(before)   # an artifact under an image's name
    target = "keep.png" if command[0] == "plot" else "keep.genrl"
    assert spectrl(*command, target) == 1
    err = capsys.readouterr().err
    assert f"error: {target} is a policy-generator artifact" in err, err
    assert f"`spectrl {command[0]}` does not write over one" in err
    assert (specs / target).read_bytes() == before
