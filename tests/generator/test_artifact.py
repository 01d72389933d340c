"""The policy-generator artifact: round trip, determinism, refusals, atomicity."""

import io
import json
import os
import zipfile

import numpy as np
import pytest
import torch

from spectrl_dsl.generator import artifact
from spectrl_dsl.generator.artifact import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ArtifactError,
    read_artifact,
    sha256_text,
    write_artifact,
)

SOURCE = "env car2d()\ntask t { spec achieve reach((5, 0), 1) }\n"


def manifest():
    return {
        "spec": {"filename": "t.spec", "source": SOURCE, "sha256": sha256_text(SOURCE)},
        "ir": {"vertices": [0, 1], "edges": [[0, 1]], "nested": {"b": 1, "a": [1.5, None]}},
        "hyperparameters": {"directions": 30, "top_directions": 8, "hidden": [30, 30]},
        "seeds": {"seed": 0},
        "edges": [{"edge": [0, 1], "architecture": {"obs_dim": 2, "action_dim": 2},
                   "tensors": {"base": "edge.0-1.base"}}],
        "guards": {},
        "metrics": {"0": {"success": 0.97}},
        "created_by": {"spectrl_dsl": "test"},
    }


def tensors():
    g = torch.Generator().manual_seed(0)
    return {"edge.0-1.base": torch.randn(1082, generator=g),
            "edge.0-1.kappa": torch.randn(2, 1082, generator=g),
            "edge.0-1.obs_mean": np.array([1.0, 2.0]),          # numpy is accepted
            "edge.0-1.obs_count": torch.tensor(7.0, dtype=torch.float64)}


def test_round_trip(tmp_path):
    path = write_artifact(tmp_path / "build" / "t.genrl", manifest(), tensors())
    assert path.exists()
    m, t = read_artifact(path)
    for key, value in manifest().items():
        assert m[key] == json.loads(json.dumps(value))
    assert m["format"] == FORMAT_NAME and m["format_version"] == FORMAT_VERSION
    assert m["tensors"]["edge.0-1.kappa"] == {"dtype": "float32", "shape": [2, 1082]}
    expected = tensors()
    assert sorted(t) == sorted(expected)
    for name, value in expected.items():
        assert torch.equal(t[name], torch.as_tensor(value))
    assert t["edge.0-1.obs_mean"].dtype == torch.float64 and t["edge.0-1.obs_count"].shape == ()
    # Writer fills in library versions unless given.
    del_versions = manifest()
    del del_versions["created_by"]
    m2, _ = read_artifact(write_artifact(tmp_path / "v.genrl", del_versions, {}))
    assert {"torch", "numpy", "safetensors", "scikit-learn"} <= set(m2["created_by"])


def test_byte_identical_rewrite(tmp_path):
    a = write_artifact(tmp_path / "a.genrl", manifest(), tensors()).read_bytes()
    for k in range(10):  # no hash-order or clock dependence anywhere
        assert write_artifact(tmp_path / f"r{k}.genrl", manifest(), tensors()).read_bytes() == a
    reordered = dict(reversed(list(manifest().items())))
    b = write_artifact(tmp_path / "b.genrl", reordered, dict(reversed(list(tensors().items()))))
    assert a == b.read_bytes()
    with zipfile.ZipFile(io.BytesIO(a)) as z:
        assert z.namelist() == ["manifest.json", "tensors.safetensors"]
        assert all(i.compress_type == zipfile.ZIP_STORED and i.date_time == (1980, 1, 1, 0, 0, 0)
                   for i in z.infolist())


def member_span(data: bytes, name: str) -> tuple[int, int]:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        info = z.getinfo(name)
    # local header: 30 bytes + name + extra, then the stored data
    name_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little")
    extra_len = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    return start, start + info.file_size


@pytest.mark.parametrize("member", ["manifest.json", "tensors.safetensors"])
def test_refuses_a_flipped_byte_inside_a_member(tmp_path, member):
    path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())
    data = bytearray(path.read_bytes())
    start, end = member_span(bytes(data), member)
    data[(start + end) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=f"{member}.*(corrupt|modified)") as err:
        read_artifact(path)
    assert str(path) in str(err.value)


def rewrite_member(path, name, new_bytes):
    """Replace a member keeping the zip valid (CRCs recomputed): a deliberate tamper."""
    with zipfile.ZipFile(path) as z:
        members = {i.filename: z.read(i.filename) for i in z.infolist()}
    members[name] = new_bytes
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for member, data in members.items():
            z.writestr(member, data)


def test_refuses_consistent_tampering(tmp_path):
    path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())
    from safetensors.torch import save

    other = tensors()
    other["edge.0-1.base"] = other["edge.0-1.base"] + 1
    blob = save({k: torch.as_tensor(v) for k, v in other.items()},
                metadata={"format": f"{FORMAT_NAME}/{FORMAT_VERSION}"})
    rewrite_member(path, "tensors.safetensors", blob)
    with pytest.raises(ArtifactError, match="tensors.safetensors was modified"):
        read_artifact(path)

    path = write_artifact(tmp_path / "m.genrl", manifest(), tensors())
    with zipfile.ZipFile(path) as z:
        m = json.loads(z.read("manifest.json"))
    m["metrics"]["0"]["success"] = 1.0
    rewrite_member(path, "manifest.json", json.dumps(m).encode())
    with pytest.raises(ArtifactError, match="manifest.json was modified"):
        read_artifact(path)


def test_refuses_truncated(tmp_path):
    path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())
    data = path.read_bytes()
    for keep in (len(data) - 10, len(data) // 2, 100):
        path.write_bytes(data[:keep])
        with pytest.raises(ArtifactError, match="truncated|corrupt"):
            read_artifact(path)


def test_refuses_wrong_version_and_wrong_format(tmp_path):
    for version, message in ((FORMAT_VERSION + 1, "newer"), (0, "unsupported format version"),
                             ("1", "not an integer")):
        path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())
        with zipfile.ZipFile(path) as z:
            m = json.loads(z.read("manifest.json"))
        m["format_version"] = version
        rewrite_member(path, "manifest.json", json.dumps(m).encode())
        with pytest.raises(ArtifactError, match=message):
            read_artifact(path)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("manifest.json", json.dumps({"format": "something-else"}))
        z.writestr("tensors.safetensors", b"")
    with pytest.raises(ArtifactError, match="not a policy-generator artifact"):
        read_artifact(other)
    plain_zip = tmp_path / "plain.zip"
    with zipfile.ZipFile(plain_zip, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(ArtifactError, match="no manifest.json"):
        read_artifact(plain_zip)


def test_refuses_random_bytes_missing_file_and_directory(tmp_path):
    junk = tmp_path / "junk.genrl"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ArtifactError, match="not a policy-generator artifact"):
        read_artifact(junk)
    with pytest.raises(ArtifactError, match="no such file") as err:
        read_artifact(tmp_path / "missing.genrl")
    assert "missing.genrl" in str(err.value)
    with pytest.raises(ArtifactError, match="directory"):
        read_artifact(tmp_path)


def test_refuses_bad_manifests_on_write(tmp_path):
    m = manifest()
    del m["guards"]
    with pytest.raises(ArtifactError, match="lacks the sections"):
        write_artifact(tmp_path / "t.genrl", m, {})
    m = manifest()
    m["spec"]["sha256"] = "0" * 64
    with pytest.raises(ArtifactError, match="sha256"):
        write_artifact(tmp_path / "t.genrl", m, {})
    m = manifest()
    m["metrics"]["0"]["reward"] = float("-inf")
    with pytest.raises(ArtifactError, match="not plain JSON"):
        write_artifact(tmp_path / "t.genrl", m, {})
    m = manifest()
    m["format"] = "x"
    with pytest.raises(ArtifactError, match="filled in by the writer"):
        write_artifact(tmp_path / "t.genrl", m, {})
    with pytest.raises(ArtifactError, match="not a tensor"):
        write_artifact(tmp_path / "t.genrl", manifest(), {"x": [1, 2]})
    assert not (tmp_path / "t.genrl").exists()


def test_crash_mid_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())
    old = path.read_bytes()
    new_manifest = manifest()
    new_manifest["seeds"] = {"seed": 1}

    def crash(fd):
        raise OSError(5, "simulated crash: disk gone")

    monkeypatch.setattr(artifact.os, "fsync", crash)
    with pytest.raises(ArtifactError, match="simulated crash"):
        write_artifact(path, new_manifest, tensors())
    assert path.read_bytes() == old
    assert sorted(os.listdir(tmp_path)) == ["t.genrl"]

    def interrupt(src, dst):
        raise KeyboardInterrupt

    monkeypatch.undo()
    monkeypatch.setattr(artifact.os, "replace", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_artifact(path, new_manifest, tensors())
    assert path.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["t.genrl"]
    monkeypatch.undo()
    write_artifact(path, new_manifest, tensors())
    assert read_artifact(path)[0]["seeds"] == {"seed": 1}


def test_never_unpickles(tmp_path, monkeypatch):
    path = write_artifact(tmp_path / "t.genrl", manifest(), tensors())

    def forbidden(*args, **kwargs):
        raise AssertionError("torch.load / pickle must not be used")

    monkeypatch.setattr(torch, "load", forbidden)
    import pickle

    monkeypatch.setattr(pickle, "loads", forbidden)
    monkeypatch.setattr(pickle, "load", forbidden)
    read_artifact(path)
