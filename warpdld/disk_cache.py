"""Results that take seconds to compute and depend only on their inputs, cached in memory and on disk
under ``$WARPDLD_CACHE`` (default ``~/.cache/warpdld``): the builder's equilibrated fluid blocks, the
relaxed cell shape, the developed flow-only states (``flows/``).

An entry is one checkpoint file (``warpdld.io.checkpoint``: atomic, checksummed), named by the SHA-256
of its inputs (JSON, also stored in it), so concurrent sweep workers never read half a file; a
missing, corrupt or foreign entry is computed again and replaced. Keys that depend on code name the source files whose change must
invalidate them (``source_digest``).
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from typing import Callable

import numpy as np

from .errors import InputError
from .io.checkpoint import load_checkpoint, save_checkpoint

_MEMORY: dict[str, dict[str, np.ndarray]] = {}


def cache_root() -> str:
    return os.environ.get("WARPDLD_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "warpdld"))


def array_digest(*arrays: np.ndarray) -> str:
    """SHA-256 of the arrays' dtypes, shapes and bytes."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def source_digest(*modules: str) -> str:
    """SHA-256 of the source files of the named modules (``warpdld.membrane``, ...)."""
    h = hashlib.sha256()
    for name in modules:
        with open(importlib.util.find_spec(name).origin, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def cached_arrays(prefix: str, key_data: dict, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """``compute()`` (a dict of arrays), or the entry ``prefix_<key>.ckpt`` stored by an earlier call with
    the same ``key_data``. The returned arrays are copies: callers may change them."""
    key_json = json.dumps(key_data, sort_keys=True)
    path = os.path.join(cache_root(), f"{prefix}_{hashlib.sha256(key_json.encode()).hexdigest()[:20]}.ckpt")
    if path not in _MEMORY:
        arrays = _load(path, key_json)
        if arrays is None:
            arrays = {name: np.asarray(a) for name, a in compute().items()}
            _store(path, key_json, arrays)
        _MEMORY[path] = arrays
    return {name: a.copy() for name, a in _MEMORY[path].items()}


def _load(path: str, key_json: str) -> dict[str, np.ndarray] | None:
    """The entry's arrays, or None: missing, torn or corrupt (the checkpoint's checksum), or another key's."""
    try:
        arrays, meta = load_checkpoint(path)
    except InputError:
        return None
    return arrays if meta.get("key") == key_json else None


def _store(path: str, key_json: str, arrays: dict[str, np.ndarray]) -> None:
    """Best effort: a cache that cannot be written (read-only home, full disk) only costs time."""
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        save_checkpoint(path, arrays, {"key": key_json})
    except OSError:
        pass
