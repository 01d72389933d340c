"""Issue 31, item 7: the loader's last internal errors.

Two kinds of hostile artifact still escaped as Python exceptions (``internal error``,
exit 70) instead of a refusal (``ArtifactError``, exit 1):

* a forged, hash-consistent manifest holding a JSON integer no float holds (``10**400``)
  where a number is read: ``math.isfinite`` and ``float()`` raise ``OverflowError``
  (``catalog.check_constraint``, ``validate._Check.number``); the same integer as an IR
  iterate's ``component`` is an index Python cannot even form;
* a zip whose directory ``zipfile`` cannot handle in another way than ``BadZipFile``: a
  flipped "version needed to extract" byte raises ``NotImplementedError`` from
  ``zipfile.ZipFile``.

Every case must exit 1 with one ``error: PATH: ...`` line naming the field, no traceback.
The header-byte sweep runs in-process through ``read_artifact``; a few spot checks run the
real entry point.
"""

import copy
import re
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from artifact_forgery import forge
from cli_helpers import spectrl
from spectrl_dsl.generator import ArtifactError, load_generator, read_artifact

ROOT = Path(__file__).resolve().parents[2]
HUGE = 10**400


# --------------------------------------------------------------------------- huge integers


def _hyper(key, index=None):
    def apply(m, value):
        if index is None:
            m["hyperparameters"][key] = value
        else:
            m["hyperparameters"][key][index] = value
    return apply


def _detour(m, value):
    m["observation"] = {"kind": "relative", "detour": value}


def _clip(m, value):
    m["edges"][0]["observation"] = {"clip": value}


def _scale(m, value):
    m["policy_input"] = {"instance_index": {"scale": value}}


def _component(m, value):
    m["ir"]["edges"][0]["target"]["ref"]["shift"][0]["iterate"]["component"] = value


#: field -> (how to set it, the text the refusal names it by)
FIELDS = {
    "iterations": (_hyper("iterations"), "hyperparameter 'iterations'"),
    "seed": (_hyper("seed"), "hyperparameter 'seed'"),
    "hidden[0]": (_hyper("hidden", 0), "hyperparameter 'hidden'"),
    "threshold": (_hyper("threshold"), "hyperparameter 'threshold'"),
    "step_size": (_hyper("step_size"), "hyperparameter 'step_size'"),
    "observation.detour": (_detour, "observation 'detour'"),
    "edge clip": (_clip, "edge v0->v1 observation clip"),
    "index scale": (_scale, "policy_input instance_index scale"),
    "iterate component": (_component, "iterate's component"),
}


def _forged(loaded, tmp_path, field, value, name="huge.genrl"):
    manifest, tensors = loaded
    manifest = copy.deepcopy(manifest)
    FIELDS[field][0](manifest, value)
    return forge(tmp_path / name, manifest, tensors)


def _one_clean_line(err, path, text):
    assert "Traceback" not in err and "internal error" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: ") and text in lines[0], err
    assert len(lines[0]) < 400, err  # the integer is quoted briefly, not in its 401 digits


@pytest.mark.parametrize("sign", [1, -1], ids=["huge", "negative-huge"])
@pytest.mark.parametrize("field", list(FIELDS))
def test_issue31_eval_refuses_an_integer_no_float_holds(loaded, tmp_path, capsys, field, sign):
    path = _forged(loaded, tmp_path, field, sign * HUGE)
    read_artifact(path)  # hash-consistent: only the validation stands in the way
    assert spectrl("eval", str(path), "--rollouts", "2") == 1
    _one_clean_line(capsys.readouterr().err, path, FIELDS[field][1])


@pytest.mark.parametrize("field", ["threshold", "observation.detour", "hidden[0]",
                                   "iterate component"])
def test_issue31_render_and_export_refuse_it_too(loaded, tmp_path, capsys, field):
    path = _forged(loaded, tmp_path, field, HUGE)
    assert spectrl("render", str(path), "-o", str(tmp_path / "drawn")) == 1
    _one_clean_line(capsys.readouterr().err, path, FIELDS[field][1])
    out = tmp_path / "x.pt"
    assert spectrl("export", str(path), "--instance", "0", "-o", str(out)) == 1
    _one_clean_line(capsys.readouterr().err, path, FIELDS[field][1])
    assert not out.exists() and not (tmp_path / "drawn").exists()


@pytest.mark.parametrize("value", [1, -2, 2**63])
def test_issue31_an_iterate_component_out_of_range_is_refused(loaded, tmp_path, value):
    """The component indexes the iterate's variables (one here): any other index failed
    at evaluation (IndexError), a huge one even before (not an index-sized integer)."""
    path = _forged(loaded, tmp_path, "iterate component", value)
    with pytest.raises(ArtifactError, match="iterate's component must be in 0..0") as info:
        load_generator(path)
    assert str(path) in str(info.value)


def test_issue31_big_but_representable_numbers_are_judged_by_their_ranges(loaded, tmp_path):
    """An integer a float holds is checked as before: by the setting's range and maximum."""
    for field, value, message in (("iterations", 10**300, "must be at most 1000000"),
                                  ("threshold", 10**300, "must be in [0, 1]"),
                                  ("observation.detour", 10**300, "a margin in [0, 1e6]")):
        path = _forged(loaded, tmp_path, field, value)
        with pytest.raises(ArtifactError, match=re.escape(message)):
            load_generator(path)


def test_issue31_catalog_constraints_take_any_integer():
    from spectrl_dsl import catalog

    for constraint in ("any", "positive", "int>=1", "prob"):
        assert "at most about 1.8e308" in catalog.check_constraint(HUGE, constraint)
        assert "at most about 1.8e308" in catalog.check_constraint(-HUGE, constraint)
    assert catalog.check_constraint(10**300, "int>=1") is None
    assert catalog.check_constraint(float("inf"), "any") == "must be a finite number"


def _leaves(node, path=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, path + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, path + (i,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path


@pytest.mark.slow
def test_issue31_a_huge_integer_anywhere_is_refused_or_harmless(loaded, tmp_path):
    """Every number of the manifest in turn (228 here; the writer's sections ``members``,
    ``tensors`` and ``manifest_sha256`` are recomputed by ``forge``) set to 10**400, and
    but for the IR's source spans (72 of them) to -10**400: the loader refuses the artifact,
    or loads one that evaluates, draws and exports."""
    from spectrl_dsl.generator.export import export_instance
    from spectrl_dsl.render import Overlay, to_pydot

    manifest, tensors = loaded
    paths = [p for p in _leaves(manifest)
             if p[0] not in ("members", "tensors", "manifest_sha256")]
    assert len(paths) > 200
    refused = 0
    for where in paths:
        for value in (HUGE,) if "span" in where else (HUGE, -HUGE):
            m = copy.deepcopy(manifest)
            node = m
            for key in where[:-1]:
                node = node[key]
            node[where[-1]] = value
            path = forge(tmp_path / "leaf.genrl", m, tensors)
            try:
                gen = load_generator(path)
            except ArtifactError as err:
                assert str(path) in str(err), (where, err)
                refused += 1
                continue
            gen.evaluate(0, rollouts=2)
            to_pydot(gen.ir, overlay=Overlay(paths=(("p", tuple(gen.path(0))),)))
            export_instance(gen, 0, tmp_path / "leaf.pt")
    assert refused >= 40  # every hyperparameter, the IR's iterate components, ...


# --------------------------------------------------------------------------- checkpoints


def _checkpoint_entry(**result):
    p = (2 * 4 + 4) + (4 * 2 + 2)  # mlp 2 -> 4 -> 2
    tensors = {"b": torch.zeros(p), "k": torch.zeros(2, p), "c": torch.ones(1),
               "mu": torch.zeros(2), "m2": torch.ones(2)}
    base = {"kappa_instances": [0], "dropped": [], "dropped_success": {}, "base_curve": [0.5],
            "kappa_curve": [0.5], "base_best": 0.5, "kappa_best": 0.5}
    entry = {"source": "v0", "dest": "v1", "result": {**base, **result},
             "tensors": {"base": "b", "kappa": "k", "norm_count": "c", "norm_mean": "mu",
                         "norm_m2": "m2"}}
    return {"edges": [entry]}, tensors


@pytest.mark.parametrize("result, message", [
    ({"base_best": HUGE}, "base_best must be a finite number"),
    ({"kappa_curve": [0.5, -HUGE]}, "kappa_curve must be a finite number"),
    ({"dropped_success": {"1": HUGE}}, "dropped_success must be a finite number"),
    ({"dropped_success": {"\u00b2": 0.5}}, "is not an instance"),  # isdigit(), int() refuses
    ({"dropped_success": {"1" * 5000: 0.5}}, "is not an instance"),  # past int()'s digit cap
])
def test_issue31_checkpoint_numbers_are_refused(result, message):
    from spectrl_dsl.generator.validate import validate_checkpoint

    manifest, tensors = _checkpoint_entry(**result)
    validate_checkpoint(*_checkpoint_entry(), {"hidden": [4], "degree": 1}, "ok.ckpt")
    with pytest.raises(ArtifactError, match=message):
        validate_checkpoint(manifest, tensors, {"hidden": [4], "degree": 1}, "x.ckpt")


# --------------------------------------------------------------------------- the zip headers


def _headers(data: bytes):
    """Offsets of every byte of the local file headers, the central directory and the end
    record of an artifact (two members, no zip comment)."""
    end = len(data) - 22
    assert data[end:end + 4] == b"PK\x05\x06"
    _, _, _, _, count, size, start, _ = struct.unpack("<4s4H2LH", data[end:])
    assert count == 2
    local, central, at = [], [], start
    for _ in range(count):
        assert data[at:at + 4] == b"PK\x01\x02"
        name_len, extra_len, comment_len = struct.unpack("<3H", data[at + 28:at + 34])
        (offset,) = struct.unpack("<L", data[at + 42:at + 46])
        central.append(range(at, at + 46 + name_len + extra_len + comment_len))
        at = central[-1].stop
        lname, lextra = struct.unpack("<2H", data[offset + 26:offset + 30])
        local.append(range(offset, offset + 30 + lname + lextra))
    return local, central, range(end, len(data))


def _flipped(data: bytes, offset: int, mask: int) -> bytes:
    b = bytearray(data)
    b[offset] ^= mask
    return bytes(b)


def test_issue31_a_flipped_version_needed_byte_is_refused(trained_artifact, tmp_path, capsys):
    data = trained_artifact.read_bytes()
    _, central, _ = _headers(data)
    for n, entry in enumerate(central):
        path = tmp_path / f"version{n}.genrl"
        path.write_bytes(_flipped(data, entry.start + 6, 0xFF))  # "version needed": 2.0 -> 23.5
        with pytest.raises(ArtifactError) as info:
            read_artifact(path)
        assert str(info.value).startswith(f"{path}: ") and "zip file version 23.5" in str(info.value)
        assert spectrl("eval", str(path)) == 1
        _one_clean_line(capsys.readouterr().err, path, "zip file version 23.5")


def test_issue31_every_header_byte_flipped_is_refused_or_loads(trained_artifact, tmp_path):
    """Each byte of the local headers, the central directory and the end record, flipped
    (all bits, then the lowest) one at a time: ``read_artifact`` refuses the file with
    ``ArtifactError`` or reads the same artifact (the hashes and CRCs vouch for it)."""
    data = trained_artifact.read_bytes()
    local, central, end = _headers(data)
    offsets = [o for r in (*local, *central, end) for o in r]
    assert len(offsets) > 200
    manifest, tensors = read_artifact(trained_artifact)
    path = tmp_path / "flipped.genrl"
    outcomes = {"refused": 0, "loaded": 0}
    escaped = []
    for offset in offsets:
        for mask in (0xFF, 0x01):
            path.write_bytes(_flipped(data, offset, mask))
            try:
                m, t = read_artifact(path)
            except ArtifactError as err:
                assert str(err).startswith(f"{path}: ") and "\n" not in str(err), err
                outcomes["refused"] += 1
                continue
            except Exception as err:  # noqa: BLE001 - what the test is looking for
                escaped.append((offset, hex(mask), f"{type(err).__name__}: {err}"))
                continue
            assert m == manifest and sorted(t) == sorted(tensors)
            outcomes["loaded"] += 1
    assert not escaped, escaped
    assert outcomes["refused"] > 100 and outcomes["loaded"] > 0, outcomes


def test_issue31_zip_errors_of_any_class_are_refusals(trained_artifact, tmp_path, monkeypatch):
    """Whatever ``zipfile`` raises opening the archive or reading a member (it parses hostile
    bytes: NotImplementedError, ValueError, OverflowError, zlib.error, EOFError, ...) is a
    refusal naming the file."""
    import zlib

    errors = [NotImplementedError("zip file version 23.5"), ValueError("negative seek"),
              OverflowError("signed short"), zlib.error("invalid distance"),
              EOFError("short read"), struct.error("unpack requires a buffer"),
              zipfile.BadZipFile("Bad magic number"), RuntimeError("encrypted")]
    for error in errors:
        def boom(*args, **kwargs):
            raise error

        with monkeypatch.context() as patch:
            patch.setattr(zipfile.ZipFile, "_RealGetContents", boom)
            with pytest.raises(ArtifactError) as info:
                read_artifact(trained_artifact)
        assert str(info.value).startswith(f"{trained_artifact}: "), error
        with monkeypatch.context() as patch:
            patch.setattr(zipfile.ZipFile, "read", boom)
            with pytest.raises(ArtifactError, match="member manifest.json") as info:
                read_artifact(trained_artifact)
        assert str(info.value).startswith(f"{trained_artifact}: "), error


# --------------------------------------------------------------------------- the real command


@pytest.mark.slow
def test_issue31_the_entry_point_exits_1_without_a_traceback(loaded, trained_artifact, tmp_path):
    """A few of the cases above through ``python -m spectrl_dsl.cli.entry spectrl``, the
    four processes side by side (each imports torch: seconds)."""
    data = trained_artifact.read_bytes()
    _, central, _ = _headers(data)
    version = tmp_path / "version.genrl"
    version.write_bytes(_flipped(data, central[0].start + 6, 0xFF))
    cases = [
        (["eval", str(_forged(loaded, tmp_path, "threshold", HUGE, "t.genrl"))],
         "hyperparameter 'threshold'"),
        (["render", str(_forged(loaded, tmp_path, "observation.detour", -HUGE, "d.genrl")),
          "-o", str(tmp_path / "drawn")], "observation 'detour'"),
        (["export", str(_forged(loaded, tmp_path, "hidden[0]", HUGE, "h.genrl")),
          "--instance", "0", "-o", str(tmp_path / "x.pt")], "hyperparameter 'hidden'"),
        (["eval", str(version)], "zip file version 23.5"),
    ]
    running = [subprocess.Popen([sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", *args],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT) for args, _ in cases]
    for (args, text), process in zip(cases, running):
        out, err = process.communicate(timeout=120)
        assert process.returncode == 1, (args, err)
        _one_clean_line(err, args[1], text)
