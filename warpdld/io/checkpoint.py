"""Atomic, checksummed checkpoints for bit-exact resume.

File format (version 1), little-endian::

    b"WARPDLD-CKPT\\n"   magic, 13 bytes
    uint64              length H of the header
    header              H bytes of UTF-8 JSON: {"format_version", "meta", "arrays": [{"name", "descr",
                        "shape", "offset", "nbytes"}]}, ``descr`` the numpy dtype descriptor
    data                the arrays' raw C-order bytes, each starting at its ``offset`` in this section
    sha256              32 bytes, digest of everything above

Arrays come back with exactly the dtype, byte order and bytes they were saved with. The file is written
to a temporary file in the same directory, fsynced, renamed over the target with ``os.replace`` and the
directory fsynced, so a crash at any point leaves either the old or the new checkpoint, never a mix.
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import struct
import tempfile

import numpy as np
from numpy.lib import format as npformat

from ..errors import InputError

MAGIC = b"WARPDLD-CKPT\n"
FORMAT_VERSION = 1
_ALIGN = 64  # arrays start on 64-byte boundaries of the data section


def save_checkpoint(path: str, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write ``arrays`` (any numpy dtype but object) and JSON-serialisable ``meta`` to ``path`` atomically.

    Temporary files left by an earlier save that crashed are removed first.
    """
    directory, base = os.path.split(os.path.abspath(path))
    for stale in glob.glob(os.path.join(directory, f".{glob.escape(base)}.*.tmp")):
        os.remove(stale)
    entries, blobs, offset = [], [], 0
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype.hasobject:
            raise TypeError(f"checkpoint array {name!r} has dtype object")
        pad = -offset % _ALIGN
        blobs.append(b"\0" * pad)
        offset += pad
        entries.append({"name": name, "descr": npformat.dtype_to_descr(a.dtype), "shape": list(a.shape),
                        "offset": offset, "nbytes": a.nbytes})
        blobs.append(a.tobytes())
        offset += a.nbytes
    header = json.dumps({"format_version": FORMAT_VERSION, "meta": meta, "arrays": entries}).encode()
    digest = hashlib.sha256()
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            for chunk in (MAGIC, struct.pack("<Q", len(header)), header, *blobs):
                digest.update(chunk)
                fh.write(chunk)
            fh.write(digest.digest())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def load_checkpoint(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        InputError: missing or unreadable file, wrong magic or format version, checksum mismatch.
    """
    key = "checkpoint"
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise InputError(key, path, f"a readable checkpoint file ({e.strerror})") from None
    if not raw.startswith(MAGIC):
        raise InputError(key, path, "a warpdld checkpoint (bad magic)")
    body, stored = raw[:-32], raw[-32:]
    if len(raw) < len(MAGIC) + 8 + 32 or hashlib.sha256(body).digest() != stored:
        raise InputError(key, path, "a complete checkpoint (checksum mismatch: truncated or corrupt)")
    (hlen,) = struct.unpack_from("<Q", body, len(MAGIC))
    start = len(MAGIC) + 8
    try:  # a valid checksum over a header that is not ours: written by other code, not torn
        header = json.loads(body[start:start + hlen])
        if header["format_version"] != FORMAT_VERSION:
            raise InputError(key, path, f"checkpoint format version {FORMAT_VERSION} "
                             f"(file has {header['format_version']})")
        data = memoryview(body)[start + hlen:]
        arrays = {}
        for e in header["arrays"]:
            dtype = npformat.descr_to_dtype(_tuples(e["descr"]))
            buf = data[e["offset"]:e["offset"] + e["nbytes"]]
            arrays[e["name"]] = np.frombuffer(buf, dtype=dtype).reshape(e["shape"]).copy()
        return arrays, header["meta"]
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(key, path, f"a warpdld checkpoint with a readable header ({type(e).__name__})") from None


def _tuples(descr):
    """JSON turned the tuples of a structured dtype descriptor into lists; numpy needs tuples back."""
    if isinstance(descr, str):
        return descr
    return [(f[0], _tuples(f[1]), *([tuple(f[2])] if len(f) > 2 else [])) for f in descr]
