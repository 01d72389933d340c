"""Issue 11 (optional part): ``SPECTRL_ARTIFACT_KEY`` signs artifacts and refuses others.

With the key set, writing adds ``manifest_hmac`` and loading requires it and verifies it: a
hash-consistent forgery (made as ``artifact_forgery.forge`` does: hashes recomputed, no key)
is refused, so is an unsigned artifact and one signed with another key.  Without the key
nothing changes: the same bytes as before, and signed artifacts load too.
"""

from __future__ import annotations

import json
import zipfile

import pytest

from artifact_forgery import ONE_EDGE, forge
from spectrl_dsl.generator import load_generator, train_to_artifact
from spectrl_dsl.generator.artifact import (KEY_VARIABLE, ArtifactError, canonical_json,
                                            read_artifact)
from spectrl_dsl.pipeline import compile_source


@pytest.fixture(scope="module")
def signed(tmp_path_factory):
    path = tmp_path_factory.mktemp("signed") / "one.genrl"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(KEY_VARIABLE, "s3cret")
        train_to_artifact(compile_source(ONE_EDGE, "one.spec"), path, seed=0)
    return path


def test_issue11_a_signed_artifact_loads_with_its_key_and_without_one(signed, monkeypatch):
    manifest, _ = read_artifact(signed)
    assert len(manifest["manifest_hmac"]) == 64
    monkeypatch.setenv(KEY_VARIABLE, "s3cret")
    assert load_generator(signed).evaluate(3, rollouts=5).rollouts == 5
    monkeypatch.delenv(KEY_VARIABLE)
    load_generator(signed)


def test_issue11_without_a_key_artifacts_are_unchanged(signed, trained_artifact, monkeypatch):
    monkeypatch.delenv(KEY_VARIABLE, raising=False)
    manifest, _ = read_artifact(trained_artifact)
    assert "manifest_hmac" not in manifest
    signed_manifest, _ = read_artifact(signed)
    # the same training: the manifests differ by the signature alone
    assert {k: v for k, v in signed_manifest.items() if k != "manifest_hmac"} == manifest


def test_issue11_with_a_key_forged_unsigned_and_foreign_artifacts_are_refused(
        signed, trained_artifact, tmp_path, monkeypatch):
    monkeypatch.setenv(KEY_VARIABLE, "s3cret")
    manifest, tensors = read_artifact(signed)
    old_signature = manifest.pop("manifest_hmac")
    manifest["hyperparameters"]["threshold"] = 0.1  # the forger's edit, hashes recomputed
    unsigned = forge(tmp_path / "unsigned.genrl", manifest, tensors)
    with pytest.raises(ArtifactError, match="not signed"):
        load_generator(unsigned)
    # the same forgery keeping the old signature (manifest_sha256 does not cover it)
    with zipfile.ZipFile(unsigned) as z:
        forged_manifest = json.loads(z.read("manifest.json"))
        blob = z.read("tensors.safetensors")
    forged_manifest["manifest_hmac"] = old_signature
    forged = tmp_path / "forged.genrl"
    with zipfile.ZipFile(forged, "w") as z:
        z.writestr("manifest.json", canonical_json(forged_manifest).encode())
        z.writestr("tensors.safetensors", blob)
    with pytest.raises(ArtifactError, match="signature does not match"):
        load_generator(forged)
    with pytest.raises(ArtifactError, match="not signed"):
        load_generator(trained_artifact)
    monkeypatch.setenv(KEY_VARIABLE, "another key")
    with pytest.raises(ArtifactError, match="signature does not match"):
        load_generator(signed)
