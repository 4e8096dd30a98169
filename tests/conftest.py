"""One fresh result cache (``warpdld.disk_cache``: fluid blocks, relaxed cells, flow pre-runs) for the
whole test session, shared by its subprocesses: tests never read a cache left by other code."""
import os
import tempfile

_CACHE = tempfile.TemporaryDirectory(prefix="warpdld-test-cache-")
os.environ["WARPDLD_CACHE"] = _CACHE.name
