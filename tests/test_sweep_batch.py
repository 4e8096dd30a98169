"""`warpdld sweep --batch`: the 2 × 2 tiny DLD sweep (Ca × Δλ) run as one batch of four replicas gives
every point the summary the unbatched sweep gives it (equal JSON) and an out.h5 whose cell frames and
stats equal the unbatched point's, and a batch killed mid-way (SIGTERM after its first checkpoint)
resumes to the same summaries."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from warpdld.cli import main
from warpdld.io.h5 import read_group
from warpdld.sweep import workspace as ws

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEP = f"""
[sweep]
scene = "{os.path.join(REPO, 'scenes', 'dld_rbc.toml')}"
[set]
geometry.spacing_um = 16.0
geometry.post_diameter_um = 5.0
fluid.number_density_per_um3 = 3.0
fluid.cutoff_um = 1.5
cells.center_um = [0.0, 8.0, 5.0]
flow.prerun_steps = 60
run.steps = 60
run.checkpoint_interval = 20
output.interval = 10
output.usd = false
[grid]
flow.capillary_number = [0.05, 0.4]
geometry.row_shift_um = [1.0, 2.0]
"""


def _summaries(workspace):
    return {os.path.basename(d): ws.read_json(os.path.join(d, ws.DONE_FILE))["summary"]
            for d in ws.point_dirs(str(workspace))}


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "tiny.toml"
    path.write_text(SWEEP)
    return str(path)


@pytest.fixture(scope="module")
def unbatched(sweep_file, tmp_path_factory):
    workspace = tmp_path_factory.mktemp("unbatched") / "ws"
    assert main(["sweep", sweep_file, "--workspace", str(workspace), "--device", "cpu", "--workers", "2"]) == 0
    return workspace, _summaries(workspace)


def _out(workspace, point):
    return os.path.join(workspace, ws.POINTS_DIR, point, ws.OUT_DIR, "out.h5")


def test_batched_sweep_gives_the_unbatched_summaries_and_files(sweep_file, unbatched, tmp_path):
    alone_workspace, unbatched = unbatched
    workspace = tmp_path / "ws"
    assert main(["sweep", sweep_file, "--workspace", str(workspace), "--device", "cpu", "--workers", "1",
                 "--batch", "4"]) == 0
    batched = _summaries(workspace)
    assert sorted(batched) == sorted(unbatched) and len(batched) == 4
    for name, summary in batched.items():
        assert summary["analysis"]["cell_u_rbc_um_s"] > 0.0  # the cells moved
        assert summary == unbatched[name], name
    done = ws.read_json(os.path.join(workspace, ws.POINTS_DIR, "Ca0.4_dl2", ws.DONE_FILE))
    assert sorted(done["batch"]) == sorted(batched) and done["bitwise_alone"] is True
    for name in batched:  # the point's own file, report for report the run job's
        frames, alone = read_group(_out(workspace, name), "fields/cell"), read_group(_out(alone_workspace, name),
                                                                                    "fields/cell")
        assert len(frames["step"]) == 6 and np.array_equal(frames["step"], alone["step"])
        assert np.array_equal(frames["vertices_um"], alone["vertices_um"]), name
        stats, alone = read_group(_out(workspace, name), "stats"), read_group(_out(alone_workspace, name), "stats")
        for column in ("step", "time_s", "temperature_kT", "mean_vx_um_s", "cell_x_um", "cell_y_um"):
            assert np.array_equal(stats[column], alone[column]), (name, column)
        # the log's reports place the cell as the run job's do
        cell = [{k: r[k] for k in ("step", "x_um", "y_um", "u_rbc_um_s")} for r in _reports(workspace, name)]
        assert len(cell) == 6 and cell == [{k: r[k] for k in cell[0]} for r in _reports(alone_workspace, name)]
    assert main(["plot", _out(workspace, "Ca0.05_dl1"), "--out", str(tmp_path / "png")]) == 0
    assert any(p.suffix == ".png" for p in (tmp_path / "png").iterdir())
    assert main(["export-usd", _out(workspace, "Ca0.05_dl1"), "--out", str(tmp_path / "cell.usda")]) == 0


def test_killed_batch_resumes_to_the_same_summaries(sweep_file, unbatched, tmp_path, capsys):
    alone_workspace, unbatched = unbatched
    workspace = tmp_path / "ws"
    cmd = [sys.executable, "-m", "warpdld", "sweep", sweep_file, "--workspace", str(workspace), "--device", "cpu",
           "--workers", "1", "--batch", "4"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    batches = workspace / "batches"
    deadline = time.time() + 600
    while not list(batches.glob("*/checkpoint.ckpt")) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.stdout.read().decode()[-2000:]
    proc.send_signal(signal.SIGTERM)  # the sweep passes it on; the batch checkpoints and stops
    out = proc.communicate(timeout=600)[0].decode()
    assert proc.returncode == 128 + signal.SIGTERM, out[-2000:]
    assert not _summaries_done(workspace), "the batch finished before the signal: nothing resumed"
    capsys.readouterr()
    assert main(["sweep", "status", str(workspace)]) == 0  # the status table reads the batch's state
    assert {ws.point_state(d) for d in ws.point_dirs(str(workspace))} == {"interrupted"}
    table = capsys.readouterr().out.splitlines()
    for d in ws.point_dirs(str(workspace)):  # each point's rows and mode so far, from its log.jsonl
        report = ws.last_report(d)
        assert report["step"] >= 20 and report["rows"] is not None
        line = next(t for t in table if t.startswith(os.path.basename(d) + " "))
        assert "interrupted" in line and f"~{report['rows']:.2f}" in line
    log = next(batches.glob("*/log.txt")).read_text()
    assert "checkpoint written" in log
    assert main(["sweep", sweep_file, "--workspace", str(workspace), "--device", "cpu", "--workers", "1",
                 "--batch", "4"]) == 0
    assert "resumed 4 replicas at step" in next(batches.glob("*/log.txt")).read_text()
    assert _physics(_summaries(workspace)) == _physics(unbatched)
    for name in unbatched:  # each file cut back to the checkpoint and continued: no row lost or doubled
        assert np.array_equal(read_group(_out(workspace, name), "fields/cell")["vertices_um"],
                              read_group(_out(alone_workspace, name), "fields/cell")["vertices_um"]), name


def _reports(workspace, point):
    path = os.path.join(workspace, ws.POINTS_DIR, point, ws.OUT_DIR, "log.jsonl")
    return [r for r in map(json.loads, open(path)) if r["event"] == "report"]


def _physics(summaries):
    """The summaries without ``prerun_loaded`` (whether the flow came from the cache: a resumed batch
    loads what its first attempt developed)."""
    return {k: {**s, "derived": {n: v for n, v in s["derived"].items() if n != "prerun_loaded"}}
            for k, s in summaries.items()}


def _summaries_done(workspace) -> bool:
    return all(os.path.exists(os.path.join(d, ws.DONE_FILE)) for d in ws.point_dirs(str(workspace)))


def test_contrast_splits_batches_only_where_it_sets_dt():
    """With the "matched" cytosol mass (dt that of C = 1) points of C = 1 and C = 5 share a batch key; with
    "solvent" (dt / s) they do not; Ca, Δλ and seed never split."""
    from warpdld.scene import load_scene
    from warpdld.sweep.run import batch_key

    def key(*over):
        return batch_key(load_scene("default", list(over)))

    assert key("cells.viscosity_ratio=1") == key("cells.viscosity_ratio=5", "flow.capillary_number=0.4",
                                                 "geometry.row_shift_um=3.6", "run.seed=9")
    solvent = "cells.cytosol_mass=solvent"
    assert key(solvent, "cells.viscosity_ratio=1") != key(solvent, "cells.viscosity_ratio=5")
    assert key("cells.viscosity_ratio=5") != key(solvent, "cells.viscosity_ratio=5")


def test_batches_put_points_of_one_row_budget_together(tmp_path):
    """A batch runs until its last replica is decided: in grid order (Δλ fastest) batches of 2 would
    pair a 2n = 35-row point with a 16-row one; grouped by the row budget, each batch holds one Δλ,
    the longest first."""
    from warpdld.analysis.dld_cell import scene_rows_target as row_target
    from warpdld.scene import load_scene
    from warpdld.sweep.run import batches

    grid = [(ca, dl) for ca in (0.05, 0.4) for dl in (2.0, 4.4)]
    points = [(load_scene("default", [f"flow.capillary_number={ca}", f"geometry.row_shift_um={dl}"]), f"Ca{ca}_dl{dl}")
              for ca, dl in grid]
    assert [row_target(s) for s, _ in points] == [35, 16, 35, 16]  # λ = 35 µm: 2n rounded up
    made = batches(points, 2, str(tmp_path))
    assert [members for _, members in made] == [["Ca0.05_dl2.0", "Ca0.4_dl2.0"], ["Ca0.05_dl4.4", "Ca0.4_dl4.4"]]
    assert len({d for d, _ in made}) == 2
    assert row_target(load_scene("default", ["run.rows=7"])) == 7


def test_a_stopped_batch_is_resumed_with_its_members(tmp_path):
    """A point whose batch left a checkpoint rejoins that batch with all its members (done ones too, so
    the checkpoint's point list matches and its progress is kept), whatever the grouping would make now;
    the other points to run are grouped afresh, without the done ones."""
    from types import SimpleNamespace

    from warpdld.scene import load_scene
    from warpdld.sweep.batch_point import CHECKPOINT
    from warpdld.sweep.run import BATCHES_DIR, pending_batches

    grid = [(ca, dl) for ca in (0.05, 0.4) for dl in (2.0, 4.4)]
    points = [SimpleNamespace(scene=load_scene("default", [f"flow.capillary_number={ca}",
                                                           f"geometry.row_shift_um={dl}"])) for ca, dl in grid]
    dirs = [str(tmp_path / ws.POINTS_DIR / f"Ca{ca}_dl{dl}") for ca, dl in grid]
    for d in dirs:
        os.makedirs(d)
    name = os.path.basename
    fresh = pending_batches(points, dirs, set(dirs), 2, str(tmp_path))
    assert [[name(d) for d in m] for _, m in fresh] == [["Ca0.05_dl2.0", "Ca0.4_dl2.0"],
                                                        ["Ca0.05_dl4.4", "Ca0.4_dl4.4"]]
    # an older grouping (Δλ mixed) was stopped after a checkpoint, one of its points decided since
    old_members = [dirs[0], dirs[1]]  # Ca0.05 at Δλ 2.0 and 4.4
    old_dir = tmp_path / BATCHES_DIR / "batch-old"
    os.makedirs(old_dir)
    (old_dir / CHECKPOINT).write_bytes(b"")
    for d in old_members:
        ws.write_json(os.path.join(d, ws.BATCH_FILE), {"batch_dir": "/elsewhere/batch-old",
                                                       "points": [name(m) for m in old_members]})
    todo = set(dirs) - {dirs[0]}  # dirs[0] is done
    made = pending_batches(points, dirs, todo, 2, str(tmp_path))
    assert made[0] == (str(old_dir), old_members)  # rejoined, the done member kept in its place
    assert [[name(d) for d in m] for _, m in made[1:]] == [["Ca0.4_dl2.0", "Ca0.4_dl4.4"]]
    (old_dir / CHECKPOINT).unlink()  # no checkpoint: nothing to resume, the points to run grouped afresh
    assert [[name(d) for d in m] for _, m in pending_batches(points, dirs, todo, 2, str(tmp_path))] == \
        [["Ca0.4_dl2.0", "Ca0.05_dl4.4"], ["Ca0.4_dl4.4"]]
