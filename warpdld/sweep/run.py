"""Running a sweep's points through an executor: local worker threads or a Dask cluster.

Each task starts one point process (``warpdld.sweep.point``) and waits for it, so the executors only
schedule; the point process holds the point's lock, resumes its checkpoint and writes its marker. The
order: for every group of points that share the flow-only pre-run (the same ``flow_prerun.cache_key``:
geometry with Δλ, fluid, drive, dt), one point goes first; the others of its group are submitted when
it has ended, so they load the developed flow instead of occupying a worker while they wait for the
cache's lock. Executors:

- ``local``: ``concurrent.futures.ThreadPoolExecutor`` with one thread per device slot: each visible
  GPU × ``workers_per_gpu`` (one small DLD cell does not fill a GPU), or ``workers`` CPU slots (default
  one per core: a CPU run is one thread).
- ``dask``: ``distributed.Client(scheduler)``; each Dask worker thread runs a point on the worker's
  device (``auto``: its first visible GPU, else the CPU). Start one worker per GPU with
  ``--nthreads K`` for K points per GPU. The workspace must be on a filesystem every worker sees.
"""
from __future__ import annotations

import concurrent.futures
import os
import queue
import signal
import subprocess
import sys
import threading

from . import workspace as ws
from .batch_point import CHECKPOINT
from ..errors import InputError
from ..io.paths import check_output_path
from .results import point_row

#: Exit status of ``warpdld sweep`` when it ran every point it could but some failed.
EXIT_FAILED_POINTS = 4
#: Directory of a workspace holding one directory per batch (``--batch``): checkpoint and log.
BATCHES_DIR = "batches"
#: Most points at once (--workers, --workers-per-gpu): a thread and a process each, so a typo like
#: 1000000000 is refused rather than exhausting memory.
MAX_WORKERS = 1024

_children: set[subprocess.Popen] = set()
_children_lock = threading.Lock()


def _run_process(args: list[str], device: str, flow_cache: str | None, log_dir: str, point_dirs: list[str],
                 what: str) -> list[dict]:
    """Run ``python -m ARGS --device DEVICE [--flow-cache C]`` (output appended to log_dir's log.txt),
    wait for it, and return one ``{"point", "rc", "state"}`` per point it ran. A process killed by a
    signal that left a point without a marker (a crash, the OOM killer) is recorded as failed here."""
    cmd = [sys.executable, "-m", *args, "--device", device]
    if flow_cache:
        cmd += ["--flow-cache", flow_cache]
    with open(os.path.join(log_dir, ws.LOG_FILE), "ab") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        with _children_lock:
            _children.add(proc)
        try:
            rc = proc.wait()
        finally:
            with _children_lock:
                _children.discard(proc)
    out = []
    for d in point_dirs:
        state = ws.point_state(d)
        # SIGINT/SIGTERM before the run's own handler was set: interrupted, not failed
        if rc < 0 and -rc not in (signal.SIGINT, signal.SIGTERM) and state not in ("done", "failed"):
            ws.write_failed(d, f"the {what}'s process died by signal {-rc}", "crash")
            state = "failed"
        out.append({"point": os.path.basename(d), "rc": rc, "state": state})
    return out


def launch_point(point_dir: str, device: str, flow_cache: str | None) -> dict:
    """Run one point in its own process (output appended to its log.txt) and wait for it.
    Returns ``{"point", "rc", "state"}``."""
    return _run_process(["warpdld.sweep.point", point_dir], device, flow_cache, point_dir, [point_dir], "point")[0]


def launch_batch(batch: tuple[str, list[str]], device: str, flow_cache: str | None) -> list[dict]:
    """Run the points of one batch in one process (``warpdld.sweep.batch_point``, output appended to
    the batch's log.txt) and wait for it. Returns one ``{"point", "rc", "state"}`` per point."""
    batch_dir, point_dirs = batch
    os.makedirs(batch_dir, exist_ok=True)
    return _run_process(["warpdld.sweep.batch_point", batch_dir, *point_dirs], device, flow_cache, batch_dir,
                        point_dirs, "batch")


def batch_key(scene) -> str:
    """Points with the same key can share a batch (``warpdld.batch``): the scene but its Ca, row shift,
    seed and, with ``cells.cytosol_mass = "matched"`` (dt that of C = 1), its contrast C (``Batch`` checks
    the rest, e.g. that the substep counts allow bitwise replicas)."""
    import json

    from ..scene import scene_to_dict

    d = scene_to_dict(scene)
    d["flow"].pop("capillary_number", None)
    d["geometry"].pop("row_shift_um", None)
    d["run"].pop("seed", None)
    if d["cells"].get("cytosol_mass", "matched") == "matched":
        d["cells"].pop("viscosity_ratio", None)
    d.pop("source", None)
    d.pop("overrides", None)  # how the scene was made, not what it is
    return json.dumps(d, sort_keys=True, default=str)


def batches(points_and_dirs, size: int, workspace: str) -> list[tuple[str, list[str]]]:
    """The points grouped by ``batch_key`` into batches of at most ``size``, inside a group the longest
    first (``analysis.dld_cell.scene_rows_target`` descending, then grid order): a batch runs until its last replica is decided,
    so points of one row budget (one Δλ) go together and few slots idle frozen. Each batch's directory
    (its checkpoint and log) is named by its points, so a rerun finds it again."""
    import hashlib

    from ..analysis.dld_cell import scene_rows_target

    groups: dict[str, list[tuple[int, int, str]]] = {}
    for k, (scene, d) in enumerate(points_and_dirs):
        groups.setdefault(batch_key(scene), []).append((-scene_rows_target(scene), k, d))
    out = []
    for group in groups.values():
        members = [d for _, _, d in sorted(group)]
        for k in range(0, len(members), size):
            chunk = members[k:k + size]
            tag = hashlib.sha256("\n".join(os.path.basename(d) for d in chunk).encode()).hexdigest()[:12]
            out.append((os.path.join(workspace, BATCHES_DIR, f"batch-{tag}"), chunk))
    return out


def pending_batches(points, dirs: list[str], todo: set, size: int, workspace: str) -> list[tuple[str, list[str]]]:
    """The batches to resume or start. A point to run whose ``batch.json`` names a batch that left a
    checkpoint rejoins it with that batch's members (done ones are built and frozen at once,
    ``batch_point``), whatever the grouping rule or the batch size is now, so its progress is not lost
    when some of its batch-mates were decided or failed since; the other points to run are grouped
    afresh (``batches``)."""
    by_name = {os.path.basename(d): d for d in dirs}
    resumed: dict[str, list[str]] = {}
    claimed: set[str] = set()
    for d in dirs:
        record = ws.read_json(os.path.join(d, ws.BATCH_FILE)) if d in todo else None
        if not record or not all(m in by_name for m in record.get("points", [])):
            continue
        batch_dir = os.path.join(workspace, BATCHES_DIR, os.path.basename(record["batch_dir"]))
        members = [by_name[m] for m in record["points"]]
        # one batch per point: a member already in an earlier resumed batch keeps that one
        if batch_dir not in resumed and not claimed & set(members) and \
                os.path.exists(os.path.join(batch_dir, CHECKPOINT)):
            resumed[batch_dir] = members
            claimed |= set(members)
    fresh = [(p.scene, d) for p, d in zip(points, dirs) if d in todo and d not in claimed]
    return list(resumed.items()) + batches(fresh, size, workspace)


def flow_group(scene, name: str) -> str:
    """The flow-only pre-run a point loads (``warpdld.flow_prerun.cache_key``, host arithmetic only):
    points with the same group share it; a point without a pre-run is a group of its own."""
    from ..builder import fluid_parameters, step_parameters
    from ..flow_prerun import cache_key, flow_only_scene, needs_prerun

    if not needs_prerun(scene):
        return f"alone:{name}"
    try:
        flow = flow_only_scene(scene)
        params, units, report = fluid_parameters(flow)
        return cache_key(scene, step_parameters(flow, params, units, report), report)[0]
    except InputError:  # the point's run reports it
        return f"alone:{name}"


def device_slots(device: str | None, workers: int | None, workers_per_gpu: int) -> list[str]:
    """The local executor's device per worker: every visible GPU (or the one named) × workers_per_gpu,
    else ``workers`` (default: the core count) CPU slots."""
    from ..cli import _init_warp, resolve_device

    if not 1 <= workers_per_gpu <= MAX_WORKERS:
        raise InputError("--workers-per-gpu", workers_per_gpu, f"an integer in [1, {MAX_WORKERS}]")
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise InputError("--workers", workers, f"an integer in [1, {MAX_WORKERS}]")
    if device not in (None, "auto", "cpu", "cuda"):
        return [resolve_device(device)] * workers_per_gpu
    gpus = 0 if device == "cpu" else _init_warp().get_cuda_device_count()
    if device == "cuda" and not gpus:
        raise InputError("--device", device, "cpu (no CUDA device found)")
    if gpus:
        return [f"cuda:{i}" for i in range(gpus) for _ in range(workers_per_gpu)]
    return ["cpu"] * (workers or os.cpu_count() or 1)


class _LocalPool:
    def __init__(self, slots: list[str]):
        self._slots = queue.SimpleQueue()
        for s in slots:
            self._slots.put(s)
        self._pool = concurrent.futures.ThreadPoolExecutor(len(slots), thread_name_prefix="warpdld-sweep")

    def _task(self, launch, target, flow_cache):
        slot = self._slots.get()
        try:
            return launch(target, slot, flow_cache)
        finally:
            self._slots.put(slot)

    def submit(self, launch, target, flow_cache):
        return self._pool.submit(self._task, launch, target, flow_cache)

    def wait_any(self, futures):
        return concurrent.futures.wait(futures, return_when=concurrent.futures.FIRST_COMPLETED)

    def close(self):
        self._pool.shutdown(wait=True)


class _DaskPool:
    def __init__(self, scheduler: str, device: str | None):
        try:
            import distributed
        except ImportError:
            raise InputError("--executor", "dask", "dask installed: python3 -m pip install '.[sweep]'") from None
        self._distributed = distributed
        try:
            self._client = distributed.Client(scheduler, timeout="30s")
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError("--scheduler", scheduler, f"the address of a running Dask scheduler ({e})") from None
        self._device = device or "auto"

    def submit(self, launch, target, flow_cache):
        name = os.path.basename(target if isinstance(target, str) else target[0])
        return self._client.submit(launch, target, self._device, flow_cache, pure=False,
                                   key=f"warpdld-{name}-{os.urandom(4).hex()}")

    def wait_any(self, futures):
        return self._distributed.wait(list(futures), return_when="FIRST_COMPLETED")

    def close(self):
        self._client.close()


def run_sweep(sweep, workspace: str, *, executor: str = "local", device: str | None = None,
              workers: int | None = None, workers_per_gpu: int = 1, scheduler: str | None = None,
              retry_failed: bool = False, batch: int = 1, echo=print) -> int:
    """Run every point of ``sweep`` in ``workspace`` that is not done (failed ones only with
    ``retry_failed``); see the module docstring. ``batch`` > 1: up to that many compatible points per
    process, as replicas of one ``warpdld.batch.Batch`` (``batch_key``). Returns 0 when every point is
    done, EXIT_FAILED_POINTS when some failed, 128 + signal when interrupted (the points checkpoint;
    rerun to resume)."""
    if batch < 1:
        raise InputError("--batch", batch, "an integer >= 1 (points per process)")
    if executor not in ("local", "dask"):
        raise InputError("--executor", executor, "local or dask")
    if executor == "dask" and not scheduler:
        raise InputError("--scheduler", scheduler, "the address of a Dask scheduler with --executor dask")
    if executor == "local" and scheduler:
        raise InputError("--scheduler", scheduler, "no --scheduler with --executor local")
    slots = device_slots(device, workers, workers_per_gpu) if executor == "local" else None
    check_output_path("--workspace", workspace, "dir")
    dirs = ws.prepare(sweep, workspace)
    cache = os.path.abspath(os.path.join(workspace, ws.FLOW_CACHE_DIR))
    states = {d: ws.point_state(d) for d in dirs}
    todo = [d for d in dirs if states[d] != "done" and (states[d] != "failed" or retry_failed)]
    skipped = len(dirs) - len(todo)
    groups: dict[str, list[str]] = {}
    done_groups = set()
    for p, d in zip(sweep.points, dirs):
        key = flow_group(p.scene, p.name)
        if states[d] == "done":
            done_groups.add(key)
        elif d in todo:
            groups.setdefault(key, []).append(d)
    where = f"{len(slots)} local worker(s) on {', '.join(sorted(set(slots)))}" if slots else f"Dask at {scheduler}"
    echo(f"sweep {sweep.name}: {len(dirs)} points in {workspace}, {skipped} skipped (done"
         f"{'' if retry_failed else ' or failed'}), {len(todo)} to run on {where}")
    pool = _LocalPool(slots) if slots else _DaskPool(scheduler, device)
    stopped = []

    def stop(signum, frame):
        stopped.append(signum)
        with _children_lock:
            for proc in _children:
                proc.send_signal(signal.SIGTERM)  # each run checkpoints and exits

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    running, ended, failed = {}, 0, 0
    try:
        if batch > 1:  # batches: each process develops (or loads) the pre-runs of its row shifts itself
            for item in pending_batches(sweep.points, dirs, set(todo), batch, workspace):
                running[pool.submit(launch_batch, item, cache)] = (None, item[1])
            groups = {}
        for key, members in groups.items():  # one per flow group first (all, if its flow is cached)
            first = members if key in done_groups else members[:1]
            for d in first:
                running[pool.submit(launch_point, d, cache)] = (key, [d])
            groups[key] = [d for d in members if d not in first]
        while running:
            finished, _ = pool.wait_any(list(running))
            for fut in finished:
                key, members = running.pop(fut)
                try:
                    results = fut.result()
                except Exception as e:  # noqa: BLE001 (a lost Dask worker, say: record, go on)
                    results = []
                    for m in members:
                        if m in todo:  # a batch-mate done before keeps its done marker alone
                            ws.write_failed(m, f"{type(e).__name__}: {e}", "executor")
                        results.append({"point": os.path.basename(m), "rc": None,
                                        "state": "failed" if m in todo else "done"})
                for d, result in zip(members, results if isinstance(results, list) else [results]):
                    if d not in todo:  # a resumed batch's member that was done before: frozen from its start
                        continue
                    ended += 1
                    failed += result["state"] == "failed"
                    echo(f"[{ended}/{len(todo)}] {result['point']}: {_describe(d, result['state'])}")
                if not stopped and key is not None:
                    for follower in groups.pop(key, []):
                        running[pool.submit(launch_point, follower, cache)] = (key, [follower])
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        pool.close()
    if stopped:
        echo(f"sweep {sweep.name}: stopped by signal {stopped[0]}; rerun the same command to resume")
        return 128 + stopped[0]
    return EXIT_FAILED_POINTS if failed else 0


def _describe(point_dir: str, state: str) -> str:
    if state == "done":
        row = point_row(point_dir)
        return (f"done in {_num(row['wall_s'], '.0f')} s  I_d {_num(row['I_d'], '.3f')}  "
                f"mode {row['mode'] or '-'}  rows {_num(row['rows'], '.2f')}")
    if state == "failed":
        return "failed: " + (ws.read_json(os.path.join(point_dir, ws.FAILED_FILE)) or {}).get("error", "?")
    return state


def _num(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)

