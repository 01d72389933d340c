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
canonical JSON without that key); with ``$SPECTRL_ARTIFACT_KEY`` set, also
``manifest_hmac`` (HMAC-SHA256 under that key of the canonical JSON without
``manifest_hmac``), which :func:`read_artifact` then requires and verifies.

:func:`write_artifact` is atomic (temporary file in the target directory,
fsync, ``os.replace``; the file gets the mode ``open()`` would give a new
file under the umask, or keeps an existing file's mode) and deterministic
(identical input gives identical bytes).

:func:`read_artifact` treats the file as hostile (docs/algorithm.md, "Threat
model"): it must be a regular file of at most :data:`MAX_ARTIFACT_BYTES`
(opened without blocking, so a FIFO or device is refused, never waited on);
the zip directory is checked before any member is read (its end record
first: at most 16 entries in 64 KiB, then exactly the two members, stored uncompressed, unencrypted, each within its cap:
:data:`MAX_MANIFEST_BYTES`, :data:`MAX_TENSORS_BYTES`); the manifest's JSON is
scanned for its nesting depth (:data:`MAX_JSON_DEPTH`) and element count
(:data:`MAX_JSON_ELEMENTS`) before it is parsed, and NaN, Infinity and
duplicate keys are refused. Then the format name and version, both hashes, the
zip CRCs and the tensor index; every problem raises :class:`ArtifactError`
naming the file. Memory stays bounded by the caps; nothing in the file is
imported, unpickled or executed. :func:`write_artifact` refuses to write what
the reader would refuse (sizes, depth, non-finite tensors).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import io
import json
import os
import platform
import re
import stat
import struct
import sys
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
    "MAX_ARTIFACT_BYTES",
    "MAX_MANIFEST_BYTES",
    "MAX_TENSORS_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_JSON_ELEMENTS",
    "temp_path_prefix",
]

FORMAT_NAME = "spectrl-genrl-policy-generator"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
TENSORS = "tensors.safetensors"
REQUIRED_SECTIONS = ("spec", "ir", "hyperparameters", "seeds", "edges", "guards", "metrics")
WRITER_SECTIONS = ("format", "format_version", "tensors", "members", "manifest_sha256",
                   "manifest_hmac")

#: The environment variable holding the key that signs and verifies artifacts (optional).
KEY_VARIABLE = "SPECTRL_ARTIFACT_KEY"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_TENSORS_TAG = f"{FORMAT_NAME}/{FORMAT_VERSION}"

#: Caps checked before anything is read into memory (docs/algorithm.md, "Threat model").
MAX_MANIFEST_BYTES = 32 * 1024 * 1024
MAX_TENSORS_BYTES = 256 * 1024 * 1024
#: The whole file: both members plus the zip headers and directory (a few hundred bytes).
MAX_ARTIFACT_BYTES = MAX_MANIFEST_BYTES + MAX_TENSORS_BYTES + 64 * 1024
#: Nesting of JSON arrays and objects (the deepest example manifest: about 30).
MAX_JSON_DEPTH = 200
#: JSON values (numbers, strings, arrays, objects) in the manifest or the tensor header.
MAX_JSON_ELEMENTS = 2_000_000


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

    from spectrl_dsl import __version__

    return {"spectrl_dsl": __version__, "python": platform.python_version(),
            "torch": torch.__version__, "numpy": np.__version__,
            "safetensors": safetensors.__version__, "scikit-learn": _sklearn_version(),
            "networkx": networkx.__version__}


def _sklearn_version() -> str:
    """scikit-learn's version without importing it (1.5-4.6 s for a spec without a guard,
    which never needs it; issue 14): the installed distribution's metadata, which is
    what ``sklearn.__version__`` reads too."""
    module = sys.modules.get("sklearn")
    if module is not None:
        return module.__version__
    try:
        return importlib.metadata.version("scikit-learn")
    except importlib.metadata.PackageNotFoundError:
        import sklearn  # not installed as a distribution: as before, from the module

        return sklearn.__version__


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
    for name, t in prepared.items():
        if t.is_floating_point() and t.numel() and not bool(torch.isfinite(t).all()):
            raise ArtifactError(path, f"tensor {name!r} holds non-finite values (inf or nan); "
                                      f"training overflowed (are the environment's parameters "
                                      f"physically sensible?)")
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
        key = artifact_key()
        if key is not None:
            full["manifest_hmac"] = _hmac(key, canonical_json(full))
        text = canonical_json(full)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ArtifactError(path, f"the manifest is not plain JSON data: {exc}") from None
    # What the reader would refuse is never written.
    if len(blob) > MAX_TENSORS_BYTES:
        raise ArtifactError(path, f"the tensors take {len(blob)} bytes; an artifact holds at "
                                  f"most {MAX_TENSORS_BYTES}")
    encoded = text.encode("utf-8")
    if len(encoded) > MAX_MANIFEST_BYTES:
        raise ArtifactError(path, f"the manifest takes {len(encoded)} bytes; an artifact holds "
                                  f"at most {MAX_MANIFEST_BYTES}")
    depth, elements = json_shape(encoded)
    if depth > MAX_JSON_DEPTH or elements > MAX_JSON_ELEMENTS:
        raise ArtifactError(path, f"the manifest is nested {depth} deep with about {elements} "
                                  f"values; the limits are {MAX_JSON_DEPTH} and {MAX_JSON_ELEMENTS}")

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for member, data in ((MANIFEST, encoded), (TENSORS, blob)):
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
    if not path.name:
        raise ArtifactError(path, "the artifact path is empty or names a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArtifactError(path, f"cannot create the directory: {exc.strerror or exc}") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=temp_path_prefix(), suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise ArtifactError(path, f"cannot write in {path.parent}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _target_mode(path))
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


def temp_path_prefix() -> str:
    """The prefix of the temporary files the writers create next to their target:
    short and fixed, so that any legal file name can be written."""
    return ".spectrl-"


def _target_mode(path: Path) -> int:
    """An existing file's mode, else what ``open()`` gives a new file under the umask."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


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


def artifact_key() -> bytes | None:
    """The signing key, ``$SPECTRL_ARTIFACT_KEY`` as UTF-8 bytes; None when unset or empty."""
    value = os.environ.get(KEY_VARIABLE)
    return value.encode("utf-8") if value else None


def _hmac(key: bytes, text: str) -> str:
    import hmac

    return hmac.new(key, text.encode("utf-8"), "sha256").hexdigest()


def _verify_signature(manifest: dict, path) -> None:
    """With ``$SPECTRL_ARTIFACT_KEY`` set: the manifest must carry ``manifest_hmac``, the
    HMAC-SHA256 under that key of the manifest without it (``manifest_sha256`` included,
    which covers the tensors' sha256 in ``members``).  Without a key nothing is checked."""
    import hmac

    key = artifact_key()
    if key is None:
        return
    signature = manifest.get("manifest_hmac")
    if signature is None:
        raise ArtifactError(path, f"the artifact is not signed, and {KEY_VARIABLE} is set: "
                                  f"refusing an unsigned artifact (unset {KEY_VARIABLE} to "
                                  f"load it anyway)")
    body = {k: v for k, v in manifest.items() if k != "manifest_hmac"}
    expected = _hmac(key, canonical_json(body))
    if not isinstance(signature, str) or not hmac.compare_digest(signature, expected):
        raise ArtifactError(path, f"the artifact's signature does not match {KEY_VARIABLE}: "
                                  f"it was modified, or signed with another key")


def read_artifact(path: os.PathLike | str) -> tuple[dict, dict[str, torch.Tensor]]:
    """``(manifest, tensors)`` of a verified artifact, or :class:`ArtifactError`.

    The manifest comes back as parsed JSON (tuples written become lists).
    """
    path = Path(path)
    with _open_bounded(path) as handle:
        looks_like_zip = False
        try:
            looks_like_zip = handle.read(4) == b"PK\x03\x04"
            _check_end_record(handle, path)
            handle.seek(0)
            archive = zipfile.ZipFile(handle)
        except ArtifactError:
            raise
        except NotImplementedError as exc:  # "zip file version 23.5": a feature zipfile lacks
            raise ArtifactError(path, f"uses a zip feature this reader does not support "
                                      f"({_reason(exc)}); an artifact is a plain zip of two "
                                      f"stored members") from None
        except Exception as exc:  # noqa: BLE001 - zipfile parsing hostile bytes: BadZipFile,
            # ValueError, OverflowError, EOFError, struct.error, ...: each one a refusal
            if looks_like_zip:
                raise ArtifactError(path, f"truncated or corrupt artifact (its zip directory is "
                                          f"unreadable: {_reason(exc)})") from None
            raise ArtifactError(path, "not a policy-generator artifact (not a zip container)") from None
        manifest, blob = _read_members(archive, path)
    return _check_tensors(manifest, blob, path)


def _read_members(archive: zipfile.ZipFile, path) -> tuple[dict, bytes]:
    with archive:
        _check_directory(archive, path)
        manifest_bytes = _member(archive, MANIFEST, path)
        manifest = parse_json(manifest_bytes, path, MANIFEST)
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
            raise ArtifactError(path, f"not a policy-generator artifact (format is "
                                      f"{_short(manifest.get('format')) if isinstance(manifest, dict) else None}, "
                                      f"expected {FORMAT_NAME!r})")
        version = manifest.get("format_version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise ArtifactError(path, f"format_version {_short(version)} is not an integer")
        if version > FORMAT_VERSION:
            raise ArtifactError(path, f"format version {version} is newer than this spectrl_dsl "
                                      f"reads ({FORMAT_VERSION}); upgrade spectrl_dsl")
        if version != FORMAT_VERSION:
            raise ArtifactError(path, f"unsupported format version {version} (this spectrl_dsl "
                                      f"reads version {FORMAT_VERSION}); retrain to rewrite it")
        body = {k: v for k, v in manifest.items() if k not in ("manifest_sha256", "manifest_hmac")}
        try:
            expected_manifest = sha256_text(canonical_json(body))
        except (ValueError, RecursionError) as exc:
            raise ArtifactError(path, f"{MANIFEST} holds non-standard JSON: {exc}") from None
        if manifest.get("manifest_sha256") != expected_manifest:
            raise ArtifactError(path, f"{MANIFEST} was modified: its sha256 does not match "
                                      f"manifest_sha256")
        _verify_signature(manifest, path)
        blob = _member(archive, TENSORS, path)
    return manifest, blob


def _check_tensors(manifest: dict, blob: bytes, path) -> tuple[dict, dict[str, torch.Tensor]]:
    members = manifest.get("members")
    member = members.get(TENSORS) if isinstance(members, dict) else None
    if not isinstance(member, dict) or member.get("sha256") != _sha256(blob) \
            or member.get("size") != len(blob):
        raise ArtifactError(path, f"{TENSORS} was modified: its sha256 or size does not match the manifest")
    tensors = _load_tensors(blob, path)
    index = manifest.get("tensors")
    if not isinstance(index, dict) or not all(isinstance(v, dict) for v in index.values()):
        raise ArtifactError(path, "the manifest's 'tensors' index must map each tensor name to "
                                  "its dtype and shape")
    if sorted(index) != sorted(tensors):
        raise ArtifactError(path, f"the tensors {_short(sorted(tensors))} do not match the manifest's "
                                  f"index {_short(sorted(index))}")
    for name, t in tensors.items():
        entry = index[name]
        if entry.get("shape") != list(t.shape) or entry.get("dtype") != str(t.dtype).removeprefix("torch."):
            raise ArtifactError(path, f"tensor {name!r} is {t.dtype} {list(t.shape)}, the manifest says "
                                      f"{_short(entry.get('dtype'))} {_short(entry.get('shape'))}")
    spec = manifest.get("spec", {})
    if isinstance(spec, dict) and isinstance(spec.get("source"), str) \
            and spec.get("sha256") != sha256_text(spec["source"]):
        raise ArtifactError(path, "the spec source does not match its sha256")
    return manifest, tensors


def _reason(exc: BaseException) -> str:
    """An exception's message on one line, cut short (or its type when it has none)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def _short(value, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters: messages quote hostile data briefly."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _open_bounded(path: Path):
    """A binary file object on ``path``: a regular file of at most :data:`MAX_ARTIFACT_BYTES`.

    Opened with ``O_NONBLOCK``, so a FIFO (or a device) is refused by ``fstat``
    instead of blocking the open. The zip directory is then read from the file
    and only the members that pass its checks are read into memory.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise ArtifactError(path, "no such file") from None
    except IsADirectoryError:
        raise ArtifactError(path, "is a directory, not an artifact file") from None
    except OSError as exc:
        raise ArtifactError(path, f"cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ArtifactError(path, "is a directory, not an artifact file")
        if not stat.S_ISREG(info.st_mode):
            raise ArtifactError(path, "is not a regular file (a FIFO, socket or device); "
                                      "an artifact is a file")
        if info.st_size > MAX_ARTIFACT_BYTES:
            raise ArtifactError(path, f"is {info.st_size} bytes, larger than any artifact "
                                      f"(the limit is {MAX_ARTIFACT_BYTES} bytes)")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


#: An artifact's zip directory: two entries of a few dozen bytes each.
_MAX_DIRECTORY_ENTRIES = 16
_MAX_DIRECTORY_BYTES = 64 * 1024


def _check_end_record(handle, path) -> None:
    """The zip's end-of-directory record, found as ``zipfile`` finds it (the last 64 KiB),
    before ``zipfile`` parses the directory: a few entries and a small directory, or
    refused. Otherwise a file within the size cap could hold millions of directory
    entries, each a Python object (gigabytes)."""
    size = handle.seek(0, os.SEEK_END)
    start = max(0, size - (_MAX_DIRECTORY_BYTES + 22))
    handle.seek(start)
    tail = handle.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return  # no end record: zipfile says "not a zip" or "truncated"
    _, _, _, on_disk, total, dir_size, _, _ = struct.unpack("<4s4H2LH", tail[at:at + 22])
    if 0xFFFF in (on_disk, total) or dir_size == 0xFFFFFFFF:
        raise ArtifactError(path, "uses zip64 records; an artifact is a small plain zip")
    if total > _MAX_DIRECTORY_ENTRIES or dir_size > _MAX_DIRECTORY_BYTES:
        raise ArtifactError(path, f"holds {total} members in a {dir_size}-byte directory; an "
                                  f"artifact has exactly two: [{MANIFEST!r}, {TENSORS!r}]")


_CAPS = {MANIFEST: MAX_MANIFEST_BYTES, TENSORS: MAX_TENSORS_BYTES}


def _check_directory(archive: zipfile.ZipFile, path) -> None:
    """The zip directory, before any member is read: exactly the two members, in order,
    stored (not compressed: no decompression bomb), unencrypted, each within its cap."""
    infos = archive.infolist()
    names = [i.filename for i in infos]
    if names != [MANIFEST, TENSORS]:
        shown = _short(names[:10] + (["..."] if len(names) > 10 else []), 200)
        if MANIFEST not in names:
            raise ArtifactError(path, f"not a policy-generator artifact (no {MANIFEST}; members {shown})")
        raise ArtifactError(path, f"unexpected members {shown}; expected [{MANIFEST!r}, {TENSORS!r}]")
    for info in infos:
        if info.compress_type != zipfile.ZIP_STORED:
            raise ArtifactError(path, f"member {info.filename} is compressed (method "
                                      f"{info.compress_type}); artifact members are stored "
                                      f"uncompressed")
        if info.flag_bits & 0x1:
            raise ArtifactError(path, f"member {info.filename} is encrypted")
        if info.file_size != info.compress_size:
            raise ArtifactError(path, f"member {info.filename} claims {info.file_size} bytes "
                                      f"but stores {info.compress_size}")
        cap = _CAPS[info.filename]
        if info.file_size > cap:
            raise ArtifactError(path, f"member {info.filename} is {info.file_size} bytes; "
                                      f"the limit is {cap}")


_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
_JSON_NON_BRACKET = re.compile(rb"[^\[\]{}]+")


def json_shape(data: bytes) -> tuple[int, int]:
    """``(depth, elements)`` of JSON text, without parsing it: the deepest nesting of
    arrays and objects, and an upper bound of the number of values (separators plus
    containers plus one). Linear time; memory about the size of ``data``."""
    bare = _JSON_STRING.sub(b'""', data)
    elements = bare.count(b",") + bare.count(b"[") + bare.count(b"{") + 1
    brackets = _JSON_NON_BRACKET.sub(b"", bare)
    del bare
    if not brackets:
        return 0, elements
    b = np.frombuffer(brackets, dtype=np.uint8)
    step = np.where((b == ord("[")) | (b == ord("{")), 1, -1).astype(np.int32)
    return int(np.cumsum(step).max()), elements


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _no_duplicates(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {_short(key)}")
        out[key] = value
    return out


def parse_json(data: bytes, path, what: str):
    """Strict, bounded JSON: UTF-8, depth <= :data:`MAX_JSON_DEPTH`, at most
    :data:`MAX_JSON_ELEMENTS` values, no NaN/Infinity, no duplicate keys."""
    depth, elements = json_shape(data)
    if depth > MAX_JSON_DEPTH:
        raise ArtifactError(path, f"{what} is nested {depth} deep; the limit is {MAX_JSON_DEPTH}")
    if elements > MAX_JSON_ELEMENTS:
        raise ArtifactError(path, f"{what} holds about {elements} JSON values; the limit is "
                                  f"{MAX_JSON_ELEMENTS}")
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant,
                          object_pairs_hook=_no_duplicates)
    except UnicodeDecodeError as exc:
        raise ArtifactError(path, f"{what} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (json.JSONDecodeError, ValueError, RecursionError) as exc:
        raise ArtifactError(path, f"{what} is not valid JSON: {exc}") from None


def _member(archive: zipfile.ZipFile, name: str, path) -> bytes:
    try:
        return archive.read(name)
    except zipfile.BadZipFile as exc:  # bad CRC-32, bad local header
        raise ArtifactError(path, f"member {name} is corrupt ({_reason(exc)})") from None
    except Exception as exc:  # noqa: BLE001 - EOFError, OSError, ValueError, NotImplementedError,
        # RuntimeError, OverflowError, zlib.error, ...: zipfile reading hostile bytes
        raise ArtifactError(path, f"member {name} is truncated or unreadable "
                                  f"({_reason(exc)})") from None


def _load_tensors(blob: bytes, path) -> dict[str, torch.Tensor]:
    if len(blob) < 8:
        raise ArtifactError(path, f"{TENSORS} is truncated")
    (header_len,) = struct.unpack("<Q", blob[:8])
    if header_len > len(blob) - 8:
        raise ArtifactError(path, f"{TENSORS} is truncated (header of {header_len} bytes)")
    try:
        header = parse_json(blob[8:8 + header_len], path, f"the header of {TENSORS}")
    except ArtifactError:
        raise ArtifactError(path, f"{TENSORS} has an unreadable header") from None
    meta = (header.get("__metadata__") or {}) if isinstance(header, dict) else None
    if meta != {"format": _TENSORS_TAG}:
        raise ArtifactError(path, f"{TENSORS} was not written by this format (metadata {_short(meta)})")
    from safetensors.torch import load

    try:
        return dict(sorted(load(blob).items()))
    except Exception as exc:  # safetensors' own error type for malformed data
        raise ArtifactError(path, f"{TENSORS} is malformed: {exc}") from None
