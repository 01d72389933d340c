"""Artifacts as an attacker writes them (issue 11 tests): hash-consistent forgeries.

``forge`` writes any manifest and tensors with both hashes recomputed and none
of the writer's checks, so that only the loader's validation stands between
the file and the generator. ``make_bzip2_bomb`` rebuilds
``tests/data/artifacts/bzip2_bomb.genrl`` (committed; it takes ~15 s to make):
a hash-consistent manifest and a tensors member that is bzip2 of 1 GiB of
zeros, 33 KB in all. The loader of c6b2ca8 decompressed it (2.3 GB RSS).
"""

import zipfile

#: One edge, a moving goal: the smallest artifact the hardening tests load.
ONE_EDGE = """env car2d
pred goal = reach((3, 2), 1)
task one {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.2, 0)
}
train 0..2
test 3..
learn { iterations = 3  kappa_iterations = 3  edge_rollouts = 10  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 20 }
"""


def forge(path, manifest, tensors=None, blob=None, compress=None):
    """Write a hash-consistent artifact as an attacker would: any manifest and tensors,
    the writer's checks skipped, ``members`` and ``manifest_sha256`` recomputed."""
    from safetensors.torch import save

    from spectrl_dsl.generator.artifact import (FORMAT_NAME, FORMAT_VERSION, TENSORS, _sha256,
                                                canonical_json, sha256_text)

    manifest = dict(manifest)
    if blob is None:
        tensors = {k: v.contiguous() for k, v in tensors.items()}
        blob = save(tensors, metadata={"format": f"{FORMAT_NAME}/{FORMAT_VERSION}"})
        manifest["tensors"] = {k: {"dtype": str(v.dtype).removeprefix("torch."),
                                   "shape": list(v.shape)} for k, v in tensors.items()}
    manifest["members"] = {TENSORS: {"sha256": _sha256(blob), "size": len(blob)}}
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    manifest["manifest_sha256"] = sha256_text(canonical_json(body))
    with zipfile.ZipFile(path, "w", compression=compress or zipfile.ZIP_STORED) as z:
        z.writestr("manifest.json", canonical_json(manifest).encode())
        z.writestr(TENSORS, blob)
    return path


def make_bzip2_bomb(path, trained, size=1 << 30):
    """``path``: the manifest of artifact ``trained`` (hashes made consistent) and a
    ``tensors.safetensors`` member of ``size`` zero bytes, bzip2-compressed."""
    from spectrl_dsl.generator.artifact import canonical_json, read_artifact, sha256_text

    manifest, _ = read_artifact(trained)
    manifest["members"] = {"tensors.safetensors": {"sha256": "0" * 64, "size": size}}
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    manifest["manifest_sha256"] = sha256_text(canonical_json(body))
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(zipfile.ZipInfo("manifest.json", date_time=(1980, 1, 1, 0, 0, 0)),
                   canonical_json(manifest).encode())
        info = zipfile.ZipInfo("tensors.safetensors", date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_BZIP2
        with z.open(info, "w") as member:
            chunk = bytes(1 << 24)
            for _ in range(size // len(chunk)):
                member.write(chunk)
    return path
