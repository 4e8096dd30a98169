"""The sweep workspace on disk: one directory per point, its state, its done marker and summary.

Layout of a workspace ``WS``::

    WS/sweep.json                the sweep as last started (file, base scene, [set], [grid], point names)
    WS/flow_cache/               flow-only pre-runs shared by points of one Δλ, fluid and drive
    WS/points/<name>/scene.toml  the point's resolved scene (every key; loads back to the same scene)
    WS/points/<name>/point.json  {"name", "overrides"}: the [set] and [grid] values that make the point
    WS/points/<name>/out/        the run's output directory (out.h5, checkpoint.ckpt)
    WS/points/<name>/log.txt     stdout and stderr of every attempt, appended
    WS/points/<name>/attempts.jsonl   one line per ended attempt: start, end, exit status, resumed
    WS/points/<name>/done.json   the done marker: {"point", "summary", "wall_s", "device", ...}
    WS/points/<name>/failed.json {"error", "kind"} of the last failed attempt

A point's state: ``done`` (done.json), ``failed`` (failed.json), ``running`` (its lock is held by a
process), ``interrupted`` (a checkpoint to resume), ``pending`` (nothing yet).
"""
from __future__ import annotations

import fcntl
import json
import math
import os

from ..errors import InputError

SCENE_FILE, POINT_FILE, OUT_DIR, LOG_FILE = "scene.toml", "point.json", "out", "log.txt"
DONE_FILE, FAILED_FILE, LOCK_FILE, ATTEMPTS_FILE = "done.json", "failed.json", "lock", "attempts.jsonl"
SWEEP_FILE, POINTS_DIR, FLOW_CACHE_DIR = "sweep.json", "points", "flow_cache"
BATCH_FILE = "batch.json"  # in a point run by ``--batch``: {"batch_dir": ...}, where its checkpoint and log are
STATES = ("done", "failed", "running", "interrupted", "pending")


def write_json(path: str, data: dict) -> None:
    """Write ``data`` atomically (a temporary file, fsync, rename): a marker is whole or absent."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1, sort_keys=True, allow_nan=False)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_json(path: str) -> dict | None:
    """A JSON object of the workspace (a marker, point.json, batch.json); None where the file is absent.

    Raises:
        InputError: the file is not a JSON object (damaged, or edited by hand).
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        return None
    except OSError as e:
        raise InputError("DIR", path, f"a readable file ({e.strerror})") from None
    except ValueError as e:  # not UTF-8, not JSON
        raise InputError("DIR", path, f"a JSON file as `warpdld sweep run` writes it ({e})") from None
    if not isinstance(data, dict):
        raise InputError("DIR", path, "a JSON object as `warpdld sweep run` writes it")
    return data


def write_failed(point_dir: str, error: str, kind: str) -> None:
    write_json(os.path.join(point_dir, FAILED_FILE), {"error": error, "kind": kind})


def append_attempt(point_dir: str, start: float, end: float, rc: int, resumed: bool) -> None:
    with open(os.path.join(point_dir, ATTEMPTS_FILE), "a", encoding="utf-8") as fh:
        fh.write(json.dumps({"start": start, "end": end, "rc": rc, "resumed": resumed}) + "\n")


def _attempts(point_dir: str) -> list[float]:
    """Wall time of each ended attempt [s]. A line that is not a whole record (cut by a kill mid-write, or
    damaged) is skipped: the file is bookkeeping, and a status or a resume must not fail on it."""
    walls = []
    try:
        with open(os.path.join(point_dir, ATTEMPTS_FILE), encoding="utf-8", errors="replace") as fh:
            for line in fh:
                try:
                    a = json.loads(line)
                    wall = float(a["end"]) - float(a["start"])
                except (ValueError, KeyError, TypeError):
                    continue
                if math.isfinite(wall):
                    walls.append(wall)
    except FileNotFoundError:
        pass
    return walls


def attempts_wall_s(point_dir: str) -> float:
    """Wall time of the attempts that ended (an attempt killed by SIGKILL is not counted) [s]."""
    return sum(_attempts(point_dir))


def attempts_count(point_dir: str) -> int:
    return len(_attempts(point_dir))


def _jsonable(value):
    """An HDF5 attribute as JSON data; a non-finite float becomes None (undefined, e.g. β of a short run)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    return value


def read_summary(out_dir: str, h5_name: str = "out.h5") -> dict:
    """The run's results: every ``/analysis`` attribute (flow summary; the cell's ``cell_*``) and the
    derived numbers stored at the start (requested and realised Ca, u_max, U_ave, ...)."""
    import h5py

    with h5py.File(os.path.join(out_dir, h5_name), "r") as f:
        analysis = {k: _jsonable(v) for k, v in f["analysis"].attrs.items()} if "analysis" in f else {}
        derived = json.loads(f.attrs["derived_json"]) if "derived_json" in f.attrs else {}
    return {"analysis": analysis, "derived": {k: _jsonable(v) for k, v in derived.items()}}


def _locked(point_dir: str) -> bool:
    path = os.path.join(point_dir, LOCK_FILE)
    if not os.path.exists(path):
        return False
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh, fcntl.LOCK_UN)
    return False


def point_state(point_dir: str, locked_by_us: bool = False) -> str:
    """One of STATES (see the module docstring)."""
    if os.path.exists(os.path.join(point_dir, DONE_FILE)):
        return "done"
    if not locked_by_us and _locked(point_dir):
        return "running"
    if os.path.exists(os.path.join(point_dir, FAILED_FILE)):
        return "failed"
    if os.path.exists(os.path.join(point_dir, OUT_DIR, "checkpoint.ckpt")):
        return "interrupted"
    batch = _batch_dir(point_dir)
    if batch and os.path.exists(os.path.join(batch, "checkpoint.ckpt")):
        return "interrupted"
    return "pending"


def _batch_dir(point_dir: str) -> str | None:
    """The batch directory of a point run by ``--batch`` (None otherwise)."""
    info = read_json(os.path.join(point_dir, BATCH_FILE))
    return info.get("batch_dir") if info else None


def prepare(sweep, workspace: str) -> list[str]:
    """Create the workspace and every point's directory with its resolved scene; return the point
    directories in grid order. A point directory that exists must hold the same resolved scene.

    Raises:
        InputError: the workspace is a file, or a point's existing scene differs from this sweep's.
    """
    from .spec import scene_toml

    if os.path.exists(workspace) and not os.path.isdir(workspace):
        raise InputError("--workspace", workspace, "a directory")
    texts = {p.name: scene_toml(p.scene) for p in sweep.points}
    for p in sweep.points:  # check all before writing any
        old = os.path.join(workspace, POINTS_DIR, p.name, SCENE_FILE)
        if os.path.exists(old) and _scene_body(_read_text(old)) != _scene_body(texts[p.name]):
            raise InputError("--workspace", workspace, f"a workspace whose point {p.name} has this sweep's "
                             f"resolved scene (it differs: the base scene or [set] changed; use a new workspace)")
    os.makedirs(os.path.join(workspace, FLOW_CACHE_DIR), exist_ok=True)
    dirs = []
    for p in sweep.points:
        d = os.path.join(workspace, POINTS_DIR, p.name)
        os.makedirs(d, exist_ok=True)
        if not os.path.exists(os.path.join(d, SCENE_FILE)):
            _write_text(os.path.join(d, SCENE_FILE), texts[p.name])
            write_json(os.path.join(d, POINT_FILE), {"name": p.name, "overrides": p.overrides})
        dirs.append(d)
    write_json(os.path.join(workspace, SWEEP_FILE), {
        "sweep_file": sweep.path, "name": sweep.name, "scene": sweep.scene_ref, "set": sweep.fixed,
        "grid": sweep.grid, "points": [p.name for p in sweep.points]})
    return dirs


def _scene_body(text: str) -> str:
    """The scene without its comment line (which names the sweep file's path)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("#"))


def _read_text(path: str) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as e:
        raise InputError("--workspace", path, f"a readable resolved scene ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise InputError("--workspace", path, f"a UTF-8 resolved scene ({e})") from None


def _write_text(path: str, text: str) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)


def point_dirs(workspace: str) -> list[str]:
    """Every point directory of a workspace, sorted by name.

    Raises:
        InputError: ``workspace`` is not a sweep workspace.
    """
    root = os.path.join(workspace, POINTS_DIR)
    if not os.path.isdir(root):
        raise InputError("DIR", workspace, f"a sweep workspace (a directory with {POINTS_DIR}/)")
    return [os.path.join(root, n) for n in sorted(os.listdir(root))
            if os.path.isfile(os.path.join(root, n, SCENE_FILE))]


def last_report(point_dir: str) -> dict:
    """The last ``report`` record of the point's ``out/log.jsonl`` (the run job's and the batch's
    progress: step, rows, I_d, mode), or {}."""
    try:
        with open(os.path.join(point_dir, OUT_DIR, "log.jsonl"), "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - 16384))
            tail = fh.read().decode("utf-8", "replace").splitlines()
    except FileNotFoundError:
        return {}
    for line in reversed(tail):
        try:
            record = json.loads(line)
        except ValueError:  # a line cut by the seek, or being written
            continue
        if isinstance(record, dict) and record.get("event") == "report":
            return record
    return {}


def last_step(point_dir: str) -> str:
    """The progress of the point's latest attempt, e.g. '1200/5000', from the last 'step N/M' log line."""
    log = os.path.join(_batch_dir(point_dir) or point_dir, LOG_FILE)
    try:
        with open(log, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - 8192))
            tail = fh.read().decode("utf-8", "replace").splitlines()
    except FileNotFoundError:
        return ""
    for line in reversed(tail):
        if line.startswith("step "):
            return line.split()[1]
    return ""
