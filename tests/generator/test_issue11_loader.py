"""Issue 11: the loader treats an artifact as hostile.

Every case is a file an attacker (or a broken disk) could hand to
``load_generator``: it must be refused with ``ArtifactError`` naming the
problem, at load time, without running code and with bounded memory. Most are
forged: hash-consistent (``conftest.forge`` recomputes both hashes), so only
the checks of ``generator/validate.py`` and ``artifact.py`` stand in the way.
"""

import json
import os
import sys
import zipfile

import pytest
import torch

from artifact_forgery import forge
from spectrl_dsl.generator import ArtifactError, load_generator, read_artifact
from spectrl_dsl.generator.artifact import (MAX_JSON_DEPTH, MAX_MANIFEST_BYTES, canonical_json,
                                            sha256_text, write_artifact)

BASE = "edge.v0.v1.base"
KAPPA = "edge.v0.v1.kappa"
COUNT = "edge.v0.v1.norm_count"
M2 = "edge.v0.v1.norm_m2"


def _set(path, value):
    def apply(m, t):
        node = m
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return apply


def _del(path):
    def apply(m, t):
        node = m
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return apply


def _tensor(name, make):
    def apply(m, t):
        t[name] = make(t[name])
    return apply


def _gym(gym_id):
    def apply(m, t):
        m["ir"]["env"] = {"name": "gym", "gym_id": gym_id, "params": [], "span": [1, 1, 1, 10]}
    return apply


def _nan_at_0(x):
    x = x.clone()
    x.view(-1)[0] = float("nan")
    return x


CASES = {
    # item 3: wrong types, missing fields, bad tensors, absurd settings
    "a list where a dict is expected": (_set(["guards"], []), "'guards' must be a JSON object"),
    "edges not a list": (_set(["edges"], {"v0": 1}), "'edges' must be a JSON array"),
    "no train_instances": (_del(["metrics", "train_instances"]), "lacks 'train_instances'"),
    "no threshold": (_del(["hyperparameters", "threshold"]), "lacks 'threshold'"),
    "0-d norm_count": (_tensor(COUNT, lambda x: x.reshape(())), "has shape [], expected [1]"),
    "base one entry short": (_tensor(BASE, lambda x: x[:-1]), "base: tensor 'edge.v0.v1.base' has shape"),
    "kappa of another degree": (_tensor(KAPPA, lambda x: torch.cat([x, x[:1]])),
                               "has shape [3, 32], expected [2, 32]"),
    "integer tensor": (_tensor(BASE, lambda x: x.to(torch.int32)), "expected float32 or float64"),
    "rollouts = 1e9": (_set(["hyperparameters", "rollouts"], 10**9), "'rollouts' must be at most 1000000"),
    "test_horizon = 1e8": (_set(["hyperparameters", "test_horizon"], 10**8),
                           "'test_horizon' must be at most 100000"),
    "rollouts x horizon": (_set(["hyperparameters", "rollouts"], 1_000_000), "states; the limit is"),
    "rollouts = 0": (_set(["hyperparameters", "rollouts"], 0), "'rollouts' must be >= 1"),
    "rollouts = 2.5": (_set(["hyperparameters", "rollouts"], 2.5), "'rollouts' must be an integer"),
    "threshold a string": (_set(["hyperparameters", "threshold"], "0.9"), "must be a finite number"),
    "unknown hyperparameter": (_set(["hyperparameters", "evil"], 1), "unknown hyperparameter 'evil'"),
    "NaN kappa": (_tensor(KAPPA, _nan_at_0), "holds non-finite values"),
    "inf base": (_tensor(BASE, lambda x: x + float("inf")), "holds non-finite values"),
    "negative norm_m2": (_tensor(M2, lambda x: -x - 1), "holds negative values"),
    "no edges": (_set(["edges"], []), "v0->v1 have no policy"),
    "an edge the graph lacks": (_set(["edges", 0, "dest"], "v9"), "not an edge of the artifact's"),
    "a stray tensor": (lambda m, t: t.update({"extra": torch.zeros(3)}), "belong to no edge"),
    "kappa degree 100": (_set(["edges", 0, "kappa", "degree"], 100), "kappa degree must be in 0..8"),
    "a huge hidden layer": (_set(["edges", 0, "architecture", "hidden"], [10**9]),
                            "hidden width must be in 1..4096"),
    "a guard at a plain vertex": (_set(["guards", "vertices"], {"v0": {}}), "not a branching vertex"),
    "guard features": (_set(["guards", "features"], "os.system"), "must be one of index, inputs"),
    "a huge training range": (_set(["ir", "train", "ranges"], [[0, 10**12]]),
                              "train instances must be in 0..1000000"),
    "training instance 1e12": (_set(["metrics", "train_instances"], [0, 10**12]),
                               "a training instance must be in 0..1000000"),
    "a method that is a path": (_set(["method"], "../../evil"), "is not a method name"),
    "a negative index scale": (_set(["policy_input"], {"instance_index": {"scale": -1}}),
                               "scale must be positive"),
    "a broken IR": (_set(["ir", "vertices"], 7), "the manifest's IR is malformed"),
    # item 1: nothing an artifact names is imported
    "module:Env gym id": (_gym("this:CartPole-v1"), "names a module to import"),
    "unregistered gym id": (_gym("NoSuchEnv-v0"), "is not a registered gymnasium environment id"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_issue11_forged_artifacts_are_refused_at_load(loaded, tmp_path, case):
    mutate, message = CASES[case]
    manifest, tensors = loaded
    mutate(manifest, tensors)
    path = forge(tmp_path / "forged.genrl", manifest, tensors)
    read_artifact(path)  # hash-consistent: only the validation can refuse it
    with pytest.raises(ArtifactError) as info:
        load_generator(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_issue11_the_unforged_artifact_loads(loaded, tmp_path):
    manifest, tensors = loaded
    gen = load_generator(forge(tmp_path / "same.genrl", manifest, tensors))
    assert gen.evaluate(0, rollouts=5).rollouts == 5


def test_issue11_a_module_named_by_an_artifact_is_never_imported(loaded, tmp_path, monkeypatch):
    marker = tmp_path / "marker"
    (tmp_path / "spectrl_evil_mod.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\n"
        "import gymnasium\n"
        "gymnasium.register(id='Evil-v0', entry_point='gymnasium.envs.classic_control:CartPoleEnv')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    manifest, tensors = loaded
    _gym("spectrl_evil_mod:Evil-v0")(manifest, tensors)
    path = forge(tmp_path / "evil.genrl", manifest, tensors)
    with pytest.raises(ArtifactError, match="names a module to import"):
        load_generator(path)
    assert not marker.exists() and "spectrl_evil_mod" not in sys.modules
    # And the environment layer refuses such an id whoever asks (a spec names it too).
    from spectrl_dsl.envs import EnvError, make_env

    with pytest.raises(EnvError, match="names a module"):
        make_env("gym", {}, "spectrl_evil_mod:Evil-v0")
    assert not marker.exists() and "spectrl_evil_mod" not in sys.modules


# --------------------------------------------------------------------------- the container


def _zip(path, members, compress=zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, "w", compression=compress) as z:
        for name, data in members:
            z.writestr(name, data)
    return path


@pytest.mark.parametrize("method", [zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
def test_issue11_compressed_members_are_refused_before_they_are_read(trained_artifact, tmp_path,
                                                                     method, monkeypatch):
    with zipfile.ZipFile(trained_artifact) as z:
        members = [(i.filename, z.read(i.filename)) for i in z.infolist()]
    path = _zip(tmp_path / "c.genrl", members, method)

    def never(*args, **kwargs):
        raise AssertionError("a compressed member was opened")

    monkeypatch.setattr(zipfile.ZipFile, "read", never)
    with pytest.raises(ArtifactError, match="is compressed .* stored uncompressed"):
        read_artifact(path)


def test_issue11_oversized_members_and_files_are_refused_from_the_directory(tmp_path):
    big = _zip(tmp_path / "big.genrl", [("manifest.json", b" " * (MAX_MANIFEST_BYTES + 1)),
                                        ("tensors.safetensors", b"")])
    with pytest.raises(ArtifactError, match=f"manifest.json is {MAX_MANIFEST_BYTES + 1} bytes; "
                                            f"the limit is {MAX_MANIFEST_BYTES}"):
        read_artifact(big)
    sparse = tmp_path / "sparse.genrl"
    with open(sparse, "wb") as f:
        f.truncate(400 * 1024 * 1024)  # a hole: no disk used, no bytes read
    with pytest.raises(ArtifactError, match="larger than any artifact"):
        read_artifact(sparse)


def test_issue11_special_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "fifo.genrl"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer forever
    with pytest.raises(ArtifactError, match="not a regular file"):
        read_artifact(fifo)
    with pytest.raises(ArtifactError, match="not a regular file"):
        read_artifact("/dev/zero")
    with pytest.raises(ArtifactError, match="is a directory"):
        read_artifact(tmp_path)


def _manifest_zip(tmp_path, text: bytes):
    return _zip(tmp_path / "m.genrl", [("manifest.json", text), ("tensors.safetensors", b"")])


def test_issue11_json_is_bounded_and_strict(tmp_path):
    deep = _manifest_zip(tmp_path, b"[" * 100_000 + b"]" * 100_000)  # no hash needed to try
    with pytest.raises(ArtifactError, match=f"nested 100000 deep; the limit is {MAX_JSON_DEPTH}"):
        read_artifact(deep)
    brackets_in_strings = json.dumps({"format": "x", "s": "[" * 10_000}).encode()
    with pytest.raises(ArtifactError, match="not a policy-generator artifact"):
        read_artifact(_manifest_zip(tmp_path, brackets_in_strings))  # strings do not nest
    many = _manifest_zip(tmp_path, b"[" + b"0," * 2_000_001 + b"0]")
    with pytest.raises(ArtifactError, match="JSON values; the limit is 2000000"):
        read_artifact(many)
    with pytest.raises(ArtifactError, match="NaN is not a JSON number"):
        read_artifact(_manifest_zip(tmp_path, b'{"format": NaN}'))
    with pytest.raises(ArtifactError, match="duplicate key 'format'"):
        read_artifact(_manifest_zip(tmp_path, b'{"format": 1, "format": 2}'))
    with pytest.raises(ArtifactError, match="not UTF-8"):
        read_artifact(_manifest_zip(tmp_path, b'{"format": "\xff"}'))
    with pytest.raises(ArtifactError, match="not valid JSON"):
        read_artifact(_manifest_zip(tmp_path, b'{"n": 1' + b"1" * 5000 + b"}"))  # int digit cap


def test_issue11_the_writer_refuses_what_the_reader_would(tmp_path):
    source = "env car2d\n"
    manifest = {"spec": {"source": source, "sha256": sha256_text(source)}, "ir": {},
                "hyperparameters": {}, "seeds": {}, "edges": [], "guards": {}, "metrics": {}}
    with pytest.raises(ArtifactError, match="non-finite values"):
        write_artifact(tmp_path / "a.genrl", manifest, {"x": torch.tensor([1.0, float("inf")])})
    deep = dict(manifest, metrics={"deep": json.loads("[" * 300 + "]" * 300)})
    with pytest.raises(ArtifactError, match="nested"):
        write_artifact(tmp_path / "b.genrl", deep, {"x": torch.zeros(1)})
    assert not any(tmp_path.iterdir())


def test_issue11_artifacts_get_the_umask_mode(tmp_path):
    source = "env car2d\n"
    manifest = {"spec": {"source": source, "sha256": sha256_text(source)}, "ir": {},
                "hyperparameters": {}, "seeds": {}, "edges": [], "guards": {}, "metrics": {}}
    old = os.umask(0o027)
    try:
        path = write_artifact(tmp_path / "a.genrl", manifest, {"x": torch.zeros(1)})
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640
    os.chmod(path, 0o604)  # an existing file keeps its mode
    write_artifact(path, manifest, {"x": torch.ones(1)})
    assert path.stat().st_mode & 0o777 == 0o604
    assert canonical_json({"a": 1}) == '{\n  "a": 1\n}\n'


# --------------------------------------------------------------------------- checkpoints

TWO_EDGES = """env car2d
pred a = reach((2, 0), 1)
pred b = reach((2, 2), 1)
task two {
    init normal((0, 0), 0.3)
    spec achieve a; achieve b
    update_init shift (0.2, 0)
}
train 0..1
learn { iterations = 2  kappa_iterations = 2  edge_rollouts = 10  train_rollouts = 2
        directions = 2  top_directions = 1  hidden = 4  rollouts = 10 }
"""


def _checkpoint(tmp_path):
    from spectrl_dsl.generator import train_to_artifact
    from spectrl_dsl.generator.generator import checkpoint_path
    from spectrl_dsl.learn.genrl import TrainingInterrupted
    from spectrl_dsl.pipeline import compile_source

    def stop(event):
        if event.kind == "end" and event.phase == "edge":
            raise KeyboardInterrupt

    ir = compile_source(TWO_EDGES, "two.spec")
    target = tmp_path / "two.genrl"
    with pytest.raises(TrainingInterrupted):
        train_to_artifact(ir, target, seed=0, progress=stop)
    return ir, target, checkpoint_path(target)


@pytest.mark.parametrize("mutate, message", [
    (lambda m, t: t.update({"edge.v0.v1.base": t["edge.v0.v1.base"][:-1]}),
     "which no policy with hidden = [4]"),
    (lambda m, t: t.update({"edge.v0.v1.kappa": t["edge.v0.v1.kappa"] * float("nan")}),
     "holds non-finite values"),
    (lambda m, t: m["edges"][0]["result"].pop("base_curve"), "lacks 'base_curve'"),
    (lambda m, t: m["edges"][0]["result"].update(dropped=["x"]), "dropped must be an integer"),
    (lambda m, t: m.update(edges={}), "must be a JSON array"),
])
def test_issue11_forged_checkpoints_are_refused_on_resume(tmp_path, mutate, message):
    from spectrl_dsl.generator import train_to_artifact

    ir, target, ckpt = _checkpoint(tmp_path)
    manifest, tensors = read_artifact(ckpt)
    tensors = dict(tensors)
    mutate(manifest, tensors)
    forge(ckpt, manifest, tensors)
    with pytest.raises(ArtifactError) as info:
        train_to_artifact(ir, target, seed=0, resume=True)
    assert message in str(info.value) and str(ckpt) in str(info.value)


def test_issue11_a_directory_of_millions_of_entries_is_refused_unparsed(tmp_path, monkeypatch):
    """Within the size cap a zip directory could hold millions of entries (each a Python
    object when parsed); the end record is read first and says how many."""
    import struct

    path = tmp_path / "many.genrl"
    entries = 3_000_000
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, 0xFFFE, 0xFFFE, 46 * entries, 0, 0)
    path.write_bytes(b"PK\x03\x04" + b"\0" * 64 + end)

    def never(*args, **kwargs):
        raise AssertionError("zipfile parsed the directory")

    monkeypatch.setattr(zipfile.ZipFile, "_RealGetContents", never)
    with pytest.raises(ArtifactError, match="holds 65534 members in a 138000000-byte directory"):
        read_artifact(path)
