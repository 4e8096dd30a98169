"""One fresh result cache (``warpdld.disk_cache``: fluid blocks, relaxed cells, flow pre-runs) for the
whole test session, shared by its subprocesses and by the pytest-xdist workers of one run (entries
are written atomically): tests never read a cache left by other code."""
import os
import tempfile

_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID")
if _RUN:  # one directory for all workers of this run, in the temporary folder the machine cleans
    os.environ["WARPDLD_CACHE"] = os.path.join(tempfile.gettempdir(), f"warpdld-test-cache-{_RUN}")
else:
    _CACHE = tempfile.TemporaryDirectory(prefix="warpdld-test-cache-")
    os.environ["WARPDLD_CACHE"] = _CACHE.name
