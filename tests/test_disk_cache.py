"""warpdld.disk_cache: an entry is computed once per key, read back equal from disk by a fresh process
(memory cleared), and an unreadable or foreign entry is computed again, never returned."""
import os

import numpy as np

from warpdld import disk_cache
from warpdld.io.checkpoint import save_checkpoint


def _fresh_process():
    disk_cache._MEMORY.clear()


def test_entry_is_computed_once_and_read_back_equal(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPDLD_CACHE", str(tmp_path))
    calls = []

    def compute():
        calls.append(1)
        return {"x": np.random.default_rng(3).normal(size=(50, 3)), "f": np.float64(0.25)}

    first = disk_cache.cached_arrays("t", {"a": 1}, compute)
    first["x"][:] = 0.0  # the caller's copy: the entry stays intact
    _fresh_process()
    again = disk_cache.cached_arrays("t", {"a": 1}, compute)
    assert len(calls) == 1
    assert np.array_equal(again["x"], compute()["x"]) and float(again["f"]) == 0.25
    disk_cache.cached_arrays("t", {"a": 2}, compute)  # another key, another entry
    assert len(calls) == 3 and len(list(tmp_path.glob("t_*.ckpt"))) == 2


def test_broken_or_foreign_entries_are_recomputed(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPDLD_CACHE", str(tmp_path))
    disk_cache.cached_arrays("t", {"a": 1}, lambda: {"x": np.ones(3)})
    (path,) = tmp_path.glob("t_*.ckpt")
    path.write_bytes(b"not a zip")  # a torn or damaged file
    _fresh_process()
    assert np.array_equal(disk_cache.cached_arrays("t", {"a": 1}, lambda: {"x": np.full(3, 2.0)})["x"], np.full(3, 2.0))
    save_checkpoint(str(path), {"x": np.zeros(3)}, {"key": '{"a": 9}'})  # another key's file (a hash collision)
    _fresh_process()
    assert np.array_equal(disk_cache.cached_arrays("t", {"a": 1}, lambda: {"x": np.full(3, 4.0)})["x"], np.full(3, 4.0))
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left


def test_source_digest_changes_with_the_code():
    assert disk_cache.source_digest("warpdld.cells") != disk_cache.source_digest("warpdld.membrane")
    assert disk_cache.source_digest("warpdld.cells") == disk_cache.source_digest("warpdld.cells")
