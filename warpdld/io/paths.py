"""Output paths checked before any work, so that one that cannot be written is one line (exit 2) at the
start, not a traceback at the end with a half-written file left behind."""
from __future__ import annotations

import os
import tempfile

from ..errors import InputError


def check_output_path(key: str, path: str, kind: str = "file", new: bool = False) -> None:
    """Raise InputError (naming the option ``key``) unless ``path`` can be written.

    Args:
        key: the option that gave the path, e.g. ``"--out"``.
        path: ``kind="file"``: a file to create or replace, in an existing directory;
            ``kind="dir"``: a directory to write into, created with its parents if missing.
        new: the file must not exist yet.

    A probe file is created and removed where the output will be written: permission bits say
    nothing for root, and some filesystems (``/proc``) refuse every new file all the same.
    """
    if not path:
        raise InputError(key, path, f"a {'file' if kind == 'file' else 'directory'} path (not empty)")
    if kind == "file":
        if os.path.isdir(path):
            raise InputError(key, path, "a file path (this is a directory)")
        if new and os.path.lexists(path):
            raise InputError(key, path, "a file that does not exist yet")
        where = os.path.dirname(path) or "."
        if not os.path.isdir(where):
            why = "is a file" if os.path.lexists(where) else "does not exist"
            raise InputError(key, path, f"a file in an existing directory ({where} {why})")
    else:
        if os.path.exists(path) and not os.path.isdir(path):
            raise InputError(key, path, "a directory path (this is a file)")
        where = path
        while not os.path.exists(where):  # the nearest existing ancestor: the directories are made below it
            where = os.path.dirname(where.rstrip(os.sep)) or "."
        if not os.path.isdir(where):
            raise InputError(key, path, f"a directory path ({where} is a file)")
    try:
        fd, probe = tempfile.mkstemp(prefix=".warpdld-probe-", dir=where)
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        raise InputError(key, path, f"a writable location (a file cannot be created in {where}: "
                         f"{e.strerror or e})") from None
