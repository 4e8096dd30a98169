"""One fresh result cache (``warpdld.disk_cache``: fluid blocks, relaxed cells, flow pre-runs) for the
whole test session, removed at its end: tests never read a cache left by other code. Made in the
pytest process that starts the session; pytest-xdist workers and the tests' subprocesses inherit it
(entries are written atomically, so workers share it safely)."""
import os
import tempfile

if "PYTEST_XDIST_WORKER" not in os.environ:
    _CACHE = tempfile.TemporaryDirectory(prefix="warpdld-test-cache-")
    os.environ["WARPDLD_CACHE"] = _CACHE.name
