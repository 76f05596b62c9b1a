"""Byte-reproducible array archives with a checksum.

An archive is a zip file of ``.npy`` members (``numpy.lib.format``), written with fixed member
order, fixed timestamps and no compression-level surprises, so the same arrays always give the
same bytes. Its SHA-256 is recorded in a JSON manifest beside it and checked on every load.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

_FIXED_DATE = (1980, 1, 1, 0, 0, 0)


class ChecksumError(RuntimeError):
    """An archive's bytes do not match the checksum recorded in its manifest."""


def archive_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """Serialise named arrays to deterministic zip bytes (members sorted by name).

    Parameters
    ----------
    arrays : mapping of str to ndarray
        Arrays to store; object arrays are rejected.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name in sorted(arrays):
            arr = np.asarray(arrays[name])
            if not arr.flags.c_contiguous:  # (np.ascontiguousarray would make 0-d arrays 1-d)
                arr = arr.copy(order="C")
            if arr.dtype == object:
                raise ValueError(f"array {name!r} has dtype object; archives hold plain arrays")
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue(), compresslevel=9)
    return buf.getvalue()


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def write_archive(path: Path, arrays: Mapping[str, np.ndarray], manifest: Mapping[str, Any]) -> str:
    """Write ``path`` (the zip) and ``path.with_suffix('.json')`` (the manifest with checksum).

    Returns
    -------
    str
        The archive's SHA-256.
    """
    data = archive_bytes(arrays)
    digest = sha256(data)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    full = dict(manifest)
    full["sha256"] = digest
    full["file"] = path.name
    path.with_suffix(".json").write_text(json.dumps(full, indent=2, sort_keys=True) + "\n")
    return digest


def read_manifest(path: Path) -> dict[str, Any]:
    """Read the JSON manifest that belongs to archive ``path``."""
    return json.loads(path.with_suffix(".json").read_text())


def read_archive(path: Path, expected_sha256: str | None = None) -> dict[str, np.ndarray]:
    """Read an archive, verifying its checksum against the manifest (or ``expected_sha256``).

    Raises
    ------
    ChecksumError
        If the bytes do not match the recorded checksum.
    """
    data = path.read_bytes()
    want = expected_sha256 if expected_sha256 is not None else read_manifest(path)["sha256"]
    got = sha256(data)
    if got != want:
        raise ChecksumError(
            f"{path}: checksum mismatch (expected sha256 {want}, file has {got}); the file is "
            "corrupt or was edited. Rebuild it with `contirob generate-dataset "
            f"configs/dataset_{path.stem}.yaml --out {path.parent}` or reinstall the package."
        )
    return archive_arrays(data)


def archive_arrays(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of archive bytes ``data`` (no checksum check: see :func:`read_archive`)."""
    out: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for name in zf.namelist():
            with zf.open(name) as fh:
                out[name.removesuffix(".npy")] = np.lib.format.read_array(
                    io.BytesIO(fh.read()), allow_pickle=False
                )
    return out
