"""The policy-generator artifact: one file holding everything ``policy(i)`` needs.

Container: a zip archive (``ZIP_STORED``, fixed timestamps and permissions)
with exactly two members, in this order:

* ``manifest.json``: UTF-8 JSON, keys sorted, 2-space indent, no NaN/inf;
* ``tensors.safetensors``: every tensor (base parameters, kappa coefficients,
  normalisation statistics, ...), in the safetensors format (a JSON header and
  raw little-endian data: loading it never runs code).

The manifest schema (docs/algorithm.md, "The artifact") has caller-provided
sections (:data:`REQUIRED_SECTIONS`: ``spec`` with ``source`` and ``sha256``,
``ir``, ``hyperparameters``, ``seeds``, ``edges``, ``guards``, ``metrics``; any
other keys are kept as given) and sections the writer fills in: ``format``,
``format_version``, ``created_by`` (library versions, unless the caller gave
them), ``tensors`` (name -> dtype and shape), ``members`` (sha256 and size of
``tensors.safetensors``) and ``manifest_sha256`` (sha256 of the manifest's
canonical JSON without that key).

:func:`write_artifact` is atomic (temporary file in the target directory,
fsync, ``os.replace``) and deterministic (identical input gives identical
bytes). :func:`read_artifact` checks the container, the format name and
version, both hashes, the zip CRCs and the tensor index, and raises
:class:`ArtifactError` naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import struct
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "REQUIRED_SECTIONS",
    "ArtifactError",
    "write_artifact",
    "read_artifact",
    "canonical_json",
    "sha256_text",
    "library_versions",
]

FORMAT_NAME = "spectrl-genrl-policy-generator"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
TENSORS = "tensors.safetensors"
REQUIRED_SECTIONS = ("spec", "ir", "hyperparameters", "seeds", "edges", "guards", "metrics")
WRITER_SECTIONS = ("format", "format_version", "tensors", "members", "manifest_sha256")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_TENSORS_TAG = f"{FORMAT_NAME}/{FORMAT_VERSION}"


class ArtifactError(Exception):
    """An artifact that cannot be written or read; the message names the file."""

    def __init__(self, path: os.PathLike | str, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def canonical_json(value) -> str:
    """The manifest's one serialisation: sorted keys, 2-space indent, final newline."""
    return json.dumps(value, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def library_versions() -> dict[str, str]:
    """Versions of the libraries that produced an artifact (for ``created_by``)."""
    import networkx
    import safetensors
    import sklearn

    from spectrl_dsl import __version__

    return {"spectrl_dsl": __version__, "python": platform.python_version(),
            "torch": torch.__version__, "numpy": np.__version__,
            "safetensors": safetensors.__version__, "scikit-learn": sklearn.__version__,
            "networkx": networkx.__version__}


# -- writing ------------------------------------------------------------------------


def _as_tensor(name: str, value, path) -> torch.Tensor:
    if isinstance(value, np.ndarray):
        value = torch.from_numpy(np.array(value, copy=True, order="C"))
    if not isinstance(value, torch.Tensor):
        raise ArtifactError(path, f"tensor {name!r} is a {type(value).__name__}, not a tensor or array")
    # A private contiguous copy: safetensors refuses tensors that share memory.
    return value.detach().to("cpu").contiguous().clone()


def _encode(manifest: Mapping, tensors: Mapping[str, object], path) -> bytes:
    if not isinstance(manifest, Mapping):
        raise ArtifactError(path, "the manifest must be a dict")
    missing = [k for k in REQUIRED_SECTIONS if k not in manifest]
    if missing:
        raise ArtifactError(path, f"the manifest lacks the sections {missing}")
    reserved = [k for k in WRITER_SECTIONS if k in manifest]
    if reserved:
        raise ArtifactError(path, f"the manifest sections {reserved} are filled in by the writer")
    spec = manifest["spec"]
    if not (isinstance(spec, Mapping) and isinstance(spec.get("source"), str)):
        raise ArtifactError(path, "manifest section 'spec' must hold the spec's 'source' text")
    if spec.get("sha256") != sha256_text(spec["source"]):
        raise ArtifactError(path, "manifest 'spec.sha256' is not the sha256 of 'spec.source'")

    for name in tensors:
        if not isinstance(name, str) or not name:
            raise ArtifactError(path, f"tensor names must be non-empty strings, got {name!r}")
    prepared = {name: _as_tensor(name, tensors[name], path) for name in sorted(tensors)}
    from safetensors.torch import save

    try:
        # One metadata key only: safetensors writes its metadata map in hash order.
        blob = save(prepared, metadata={"format": _TENSORS_TAG})
    except Exception as exc:  # dtype safetensors cannot store, ...
        raise ArtifactError(path, f"cannot encode the tensors: {exc}") from None

    full = dict(manifest)
    full.setdefault("created_by", library_versions())
    full["format"] = FORMAT_NAME
    full["format_version"] = FORMAT_VERSION
    full["tensors"] = {name: {"dtype": str(t.dtype).removeprefix("torch."), "shape": list(t.shape)}
                       for name, t in prepared.items()}
    full["members"] = {TENSORS: {"sha256": _sha256(blob), "size": len(blob)}}
    try:
        full["manifest_sha256"] = sha256_text(canonical_json(full))
        text = canonical_json(full)
    except (TypeError, ValueError) as exc:
        raise ArtifactError(path, f"the manifest is not plain JSON data: {exc}") from None

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for member, data in ((MANIFEST, text.encode("utf-8")), (TENSORS, blob)):
            info = zipfile.ZipInfo(member, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            archive.writestr(info, data)
    return buffer.getvalue()


def write_artifact(path: os.PathLike | str, manifest: Mapping, tensors: Mapping[str, object]) -> Path:
    """Write the artifact atomically; returns its path.

    The bytes go to a temporary file next to ``path`` that is flushed, fsynced
    and then renamed over ``path`` (``os.replace``); on any failure the
    temporary file is removed and an existing ``path`` is left untouched.
    Parent directories are created. Identical input gives identical bytes.
    """
    path = Path(path)
    data = _encode(manifest, tensors, path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArtifactError(path, f"cannot create the directory: {exc.strerror or exc}") from None
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise ArtifactError(path, f"cannot write: {exc.strerror or exc}") from None
        raise
    _fsync_directory(path.parent)
    return path


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return  # not supported on this platform
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# -- reading ------------------------------------------------------------------------


def read_artifact(path: os.PathLike | str) -> tuple[dict, dict[str, torch.Tensor]]:
    """``(manifest, tensors)`` of a verified artifact, or :class:`ArtifactError`.

    The manifest comes back as parsed JSON (tuples written become lists).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ArtifactError(path, "no such file") from None
    except IsADirectoryError:
        raise ArtifactError(path, "is a directory, not an artifact file") from None
    except OSError as exc:
        raise ArtifactError(path, f"cannot read: {exc.strerror or exc}") from None

    looks_like_zip = raw[:4] == b"PK\x03\x04"
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except zipfile.BadZipFile:
        if looks_like_zip:
            raise ArtifactError(path, "truncated or corrupt artifact (its zip directory is unreadable)") from None
        raise ArtifactError(path, "not a policy-generator artifact (not a zip container)") from None
    with archive:
        names = archive.namelist()
        if names != [MANIFEST, TENSORS]:
            if MANIFEST not in names:
                raise ArtifactError(path, f"not a policy-generator artifact (no {MANIFEST}; members {names})")
            raise ArtifactError(path, f"unexpected members {names}; expected [{MANIFEST!r}, {TENSORS!r}]")
        manifest_bytes = _member(archive, MANIFEST, path)
        try:
            manifest = json.loads(manifest_bytes.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ArtifactError(path, f"{MANIFEST} is not valid JSON: {exc}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
            raise ArtifactError(path, f"not a policy-generator artifact (format is "
                                      f"{manifest.get('format') if isinstance(manifest, dict) else None!r}, "
                                      f"expected {FORMAT_NAME!r})")
        version = manifest.get("format_version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise ArtifactError(path, f"format_version {version!r} is not an integer")
        if version > FORMAT_VERSION:
            raise ArtifactError(path, f"format version {version} is newer than this spectrl_dsl "
                                      f"reads ({FORMAT_VERSION}); upgrade spectrl_dsl")
        if version != FORMAT_VERSION:
            raise ArtifactError(path, f"unsupported format version {version} (this spectrl_dsl "
                                      f"reads version {FORMAT_VERSION}); retrain to rewrite it")
        body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
        try:
            expected_manifest = sha256_text(canonical_json(body))
        except ValueError as exc:
            raise ArtifactError(path, f"{MANIFEST} holds non-standard JSON: {exc}") from None
        if manifest.get("manifest_sha256") != expected_manifest:
            raise ArtifactError(path, f"{MANIFEST} was modified: its sha256 does not match "
                                      f"manifest_sha256")
        blob = _member(archive, TENSORS, path)

    member = manifest.get("members", {}).get(TENSORS, {})
    if member.get("sha256") != _sha256(blob) or member.get("size") != len(blob):
        raise ArtifactError(path, f"{TENSORS} was modified: its sha256 or size does not match the manifest")
    tensors = _load_tensors(blob, path)
    index = manifest.get("tensors", {})
    if sorted(index) != sorted(tensors):
        raise ArtifactError(path, f"the tensors {sorted(tensors)} do not match the manifest's index {sorted(index)}")
    for name, t in tensors.items():
        entry = index[name]
        if entry.get("shape") != list(t.shape) or entry.get("dtype") != str(t.dtype).removeprefix("torch."):
            raise ArtifactError(path, f"tensor {name!r} is {t.dtype} {list(t.shape)}, the manifest says "
                                      f"{entry.get('dtype')} {entry.get('shape')}")
    spec = manifest.get("spec", {})
    if isinstance(spec, dict) and isinstance(spec.get("source"), str) \
            and spec.get("sha256") != sha256_text(spec["source"]):
        raise ArtifactError(path, "the spec source does not match its sha256")
    return manifest, tensors


def _member(archive: zipfile.ZipFile, name: str, path) -> bytes:
    try:
        return archive.read(name)
    except zipfile.BadZipFile as exc:  # bad CRC-32, bad local header
        raise ArtifactError(path, f"member {name} is corrupt ({exc})") from None
    except (EOFError, OSError, ValueError) as exc:
        raise ArtifactError(path, f"member {name} is truncated ({exc})") from None


def _load_tensors(blob: bytes, path) -> dict[str, torch.Tensor]:
    if len(blob) < 8:
        raise ArtifactError(path, f"{TENSORS} is truncated")
    (header_len,) = struct.unpack("<Q", blob[:8])
    if header_len > len(blob) - 8:
        raise ArtifactError(path, f"{TENSORS} is truncated (header of {header_len} bytes)")
    try:
        header = json.loads(blob[8:8 + header_len].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ArtifactError(path, f"{TENSORS} has an unreadable header") from None
    meta = header.get("__metadata__") or {}
    if meta != {"format": _TENSORS_TAG}:
        raise ArtifactError(path, f"{TENSORS} was not written by this format (metadata {meta})")
    from safetensors.torch import load

    try:
        return dict(sorted(load(blob).items()))
    except Exception as exc:  # safetensors' own error type for malformed data
        raise ArtifactError(path, f"{TENSORS} is malformed: {exc}") from None
