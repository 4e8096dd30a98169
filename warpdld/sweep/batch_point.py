"""Sweep points batched in one process: ``python -m warpdld.sweep.batch_point BATCH_DIR POINT_DIR ...``.

The points (scenes that differ in Ca, Δλ, seed and C; ``warpdld.batch``) advance as replicas of one
``Batch`` on one device. Each point has its own output file, ``POINT/out/out.h5``, in the run job's
layout (docs/output.md): every ``output.interval`` steps (the run job's report steps) each undecided
replica appends its stats row (time, temperature and mean u_x of its own particles, its cell's
centre) and its cell's unwrapped vertices, and the run job's verdict rule is applied to its centre
track. A replica that is decided (or reaches its run.steps / run.time_s) gets the run job's
``/analysis`` (``driver._cell_analysis`` over its frames, the derived numbers of its run alone),
the XDMF sidecar and its ``done.json`` at once, and is frozen (``Batch.freeze``: no longer
advanced) while the others run on. The batch checkpoints to ``BATCH_DIR/checkpoint.ckpt`` (the
simulation and the centre tracks; the frames stay in the points' files, so a checkpoint does not
grow with the run) every ``run.checkpoint_interval`` steps and when stopped (SIGINT, SIGTERM: exit
128 + signal); started again with the same points it resumes bit-exactly, each point's file cut
back to the checkpoint's step, the points already done staying done. Every point's lock is held while the process runs. Exit status: 0 all
done, 2 bad input (each point's failed.json says why), 3 failed otherwise.
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import os
import sys
import time
import traceback

import numpy as np

from . import workspace as ws

CHECKPOINT = "checkpoint.ckpt"


def _open_output(point_dir: str, run, derived: dict, sim, r: int, resume_step: int | None):
    """Replica r's out.h5: created as the run job creates it (``driver.new_output``), or reopened and
    cut back to ``resume_step``."""
    from ..driver import new_output
    from ..io.h5 import H5Writer

    out = os.path.join(point_dir, ws.OUT_DIR)
    path = os.path.join(out, run.scene.output.h5_name)
    if resume_step is not None:
        return H5Writer.resume(path, resume_step)
    os.makedirs(out, exist_ok=True)
    if os.path.exists(path):  # from an attempt that ended before the batch's first checkpoint
        os.remove(path)
    return new_output(path, run.scene, run.meta, derived, run.flow_info, sim.cells.unwrapped_vertices(sim)[r])


def _replica_stats(sim, runs, x: np.ndarray) -> list[dict]:
    """Per replica, the run job's report scalars of its own moving particles (``driver.moving_velocity_stats``,
    all replicas in one grouped pass) and its cell's centre (``x``: unwrapped vertices [R, V, 3] µm)."""
    from ..driver import moving_velocity_stats
    from ..kernels.particle_types import WALL

    moving = sim.model.particle_type.numpy() != WALL
    run = runs[0]  # the replicas of a batch share dt and the units
    rows = moving_velocity_stats(sim, moving, run.meta["params"], run.meta["units"], groups=len(runs))
    for r, row in enumerate(rows):
        row.update({f"cell_{a}_um": c for a, c in zip("xyz", x[r].mean(axis=0))})
    return rows


def _finish(point_dir: str, batch, r: int, writer, track, decision, derived: dict, t0: float, device: str,
            resumed: bool, names: list[str]):
    """Replica r's end: the run job's cell summary into its out.h5, the XDMF sidecar, the done marker."""
    from ..driver import write_cell_summary
    from ..io.xdmf import write_xdmf

    run = batch.runs[r]
    write_cell_summary(writer, run.scene, run.meta, batch.cells.triangles, np.asarray(track), decision, derived)
    writer.close()
    out = os.path.join(point_dir, ws.OUT_DIR)
    write_xdmf(os.path.join(out, run.scene.output.h5_name))
    ws.write_json(os.path.join(point_dir, ws.DONE_FILE), {
        "point": os.path.basename(point_dir), "summary": ws.read_summary(out, run.scene.output.h5_name),
        "wall_s": ws.attempts_wall_s(point_dir) + (time.time() - t0), "device": device,
        "resumed": resumed, "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "batch": names, "steps": int(batch.sim.step_count), "bitwise_alone": bool(batch.bitwise_alone[r])})


def run_batch_points(batch_dir: str, point_dirs: list[str], device: str, flow_cache: str | None) -> int:
    """Run (or resume) the points of one batch; see the module docstring."""
    from ..batch import Batch, build_replica, replica_verdict
    from ..cli import _init_warp, resolve_device
    from ..driver import _json_log, _Stop, derived_numbers, run_length, track_progress, verdict_progress
    from ..errors import InputError
    from ..io.checkpoint import load_checkpoint, save_checkpoint
    from ..scene import load_scene

    t0 = time.time()
    os.makedirs(batch_dir, exist_ok=True)
    ckpt = os.path.join(batch_dir, CHECKPOINT)
    names = [os.path.basename(d) for d in point_dirs]
    done_before = {d for d in point_dirs if os.path.exists(os.path.join(d, ws.DONE_FILE))}
    resumed = os.path.exists(ckpt)
    rc = 3
    writers = []
    try:
        wp = _init_warp()
        wp.config.log_level = wp.LOG_WARNING
        dev = resolve_device(device)
        scenes = [load_scene(os.path.join(d, ws.SCENE_FILE)) for d in point_dirs]
        for key, values in (("output.interval", [s.output.interval for s in scenes]),
                            ("run.checkpoint_interval", [s.run.checkpoint_interval for s in scenes])):
            if len(set(values)) > 1:
                raise InputError(key, values[1], f"{values[0]} for every point of a batch")
        stage = lambda m: print(f"  [{time.strftime('%H:%M:%S')}] {m}", flush=True)  # noqa: E731
        runs = [build_replica(s, dev, flow_cache, log=stage) for s in scenes]
        batch = Batch(runs, dev)
        sim, R = batch.sim, batch.replica_count
        dt_s = runs[0].meta["params"].dt * runs[0].meta["units"].time_s
        interval, ck_every = scenes[0].output.interval, max(1, scenes[0].run.checkpoint_interval)
        limits = [run_length(s, dt_s) for s in scenes]
        derived = [derived_numbers(run.scene, run.meta, run.flow_info) for run in runs]
        tracks = [[] for _ in range(R)]
        finished = [os.path.exists(os.path.join(d, ws.DONE_FILE)) for d in point_dirs]
        resume_step = None
        if resumed:
            arrays, meta = load_checkpoint(ckpt)
            if meta.get("points") != names:
                raise InputError("batch", batch_dir, f"a checkpoint of the points {names} (it holds {meta.get('points')})")
            batch.sim.load_state_dict(arrays)
            tracks = [list(arrays[f"replica{r}/track"]) for r in range(R)]
            resume_step = int(meta["step"])
            stage(f"resumed {R} replicas at step {sim.step_count}")
        writers = [None if finished[r] else _open_output(d, runs[r], derived[r], sim, r, resume_step)
                   for r, d in enumerate(point_dirs)]
        logs = [_json_log(os.path.join(d, ws.OUT_DIR)) for d in point_dirs]  # each point's log.jsonl

        def record(step: int):
            x = batch.cells.unwrapped_vertices(sim)
            if not np.all(np.isfinite(x)):
                raise RuntimeError(f"a non-finite membrane position by step {step}")
            stats = _replica_stats(sim, runs, x)
            for r, writer in enumerate(writers):
                if finished[r]:
                    continue
                tracks[r].append([step * dt_s, *x[r].mean(axis=0)[:2]])
                if "stats" in runs[r].scene.output.fields:
                    writer.append("stats", step, **{k: np.float64(v) for k, v in stats[r].items()})
                if "cell" in runs[r].scene.output.fields:
                    writer.append("fields/cell", step, units={"vertices_um": "µm"}, vertices_um=x[r].astype(np.float32))
                writer.flush()

        def checkpoint():
            a = batch.sim.state_dict()
            for r in range(R):
                a[f"replica{r}/track"] = np.asarray(tracks[r], np.float64).reshape(-1, 3)
            save_checkpoint(ckpt, a, {"points": names, "step": sim.step_count})

        for r in range(R):  # points done before (a crash between a done marker and a checkpoint)
            if finished[r]:
                batch.freeze(r)
        if not resumed:  # the run job's track starts at step 0, its frames at the first report
            x0 = batch.cells.unwrapped_vertices(sim)
            for r in range(R):
                tracks[r].append([0.0, *x0[r].mean(axis=0)[:2]])
        stage(f"batch of {R} replicas ({sim.model.particle_count} particles), {sum(finished)} done")
        start, start_step = time.perf_counter(), sim.step_count
        with _Stop() as stop:
            while not all(finished):
                grown = len(sim.list_growths)
                sim.run(interval)
                s = sim.step_count
                for growth in sim.list_growths[grown:]:
                    stage(f"Verlet list capacity {growth['capacity_from']} -> {growth['capacity_to']} "
                          f"at step {growth['step']}")
                record(s)
                for r, (run, d) in enumerate(zip(runs, point_dirs)):
                    if finished[r]:
                        continue
                    track = np.asarray(tracks[r])
                    v = replica_verdict(run, track)
                    logs[r]({"event": "report", "step": s, "time_s": s * dt_s, **verdict_progress(v),
                             **track_progress(track)})
                    if v.decided or (limits[r] is not None and s >= limits[r]):
                        _finish(d, batch, r, writers[r], tracks[r], v, derived[r], t0, dev, resumed, names)
                        finished[r] = True
                        batch.freeze(r)
                        stage(f"{os.path.basename(d)}: {v.mode or '-'} after {v.rows} rows at step {s}")
                rate = (s - start_step) / max(time.perf_counter() - start, 1e-9)
                print(f"step {s}  {sum(finished)}/{R} replicas done, {rate:.0f} steps/s", flush=True)
                if s % ck_every < interval or stop.signal is not None:
                    checkpoint()
                if stop.signal is not None:
                    print(f"stopped by signal {stop.signal} at step {s}; checkpoint written", flush=True)
                    rc = 128 + int(stop.signal)
                    break
            else:
                rc = 0
    except InputError as e:
        for d in point_dirs:
            if not os.path.exists(os.path.join(d, ws.DONE_FILE)):
                ws.write_failed(d, str(e), "input")
        rc = 2
    except Exception as e:  # noqa: BLE001 (recorded on every point of the batch)
        traceback.print_exc()
        for d in point_dirs:
            if not os.path.exists(os.path.join(d, ws.DONE_FILE)):
                ws.write_failed(d, f"{type(e).__name__}: {e}", "error")
        rc = 3
    finally:
        for writer in writers:
            if writer is not None:
                writer.close()
    for d in point_dirs:
        if d not in done_before:  # a done batch-mate of a resumed batch made no attempt
            ws.append_attempt(d, t0, time.time(), rc, resumed)
    return rc


def main(argv: list[str] | None = None) -> int:
    from .point import _die_with_parent

    p = argparse.ArgumentParser(prog="python -m warpdld.sweep.batch_point")
    p.add_argument("batch_dir")
    p.add_argument("point_dirs", nargs="+")
    p.add_argument("--device", default="auto")
    p.add_argument("--flow-cache", default=None)
    args = p.parse_args(argv)
    _die_with_parent()
    with contextlib.ExitStack() as locks:
        for d in sorted(args.point_dirs):  # a fixed order: two processes never deadlock
            fh = locks.enter_context(open(os.path.join(d, ws.LOCK_FILE), "a"))
            fcntl.flock(fh, fcntl.LOCK_EX)
        pending = [d for d in args.point_dirs if ws.point_state(d, locked_by_us=True) != "done"]
        if not pending:
            return 0
        for d in pending:
            if os.path.exists(os.path.join(d, ws.FAILED_FILE)):
                os.remove(os.path.join(d, ws.FAILED_FILE))  # a retry
            ws.write_json(os.path.join(d, ws.BATCH_FILE), {"batch_dir": os.path.abspath(args.batch_dir),
                                                           "points": [os.path.basename(p) for p in args.point_dirs]})
        print(f"warpdld sweep batch {args.batch_dir}: {len(args.point_dirs)} points on {args.device} "
              f"(pid {os.getpid()})", flush=True)
        return run_batch_points(args.batch_dir, args.point_dirs, args.device, args.flow_cache)


if __name__ == "__main__":
    sys.exit(main())
