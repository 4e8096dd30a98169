"""The run job's watchdog and failure paths: an injected NaN ends the run at the next report with one
line naming the step and exit 3, after a checkpoint of the last good report, which resumes; a stalled
run ends the same way from the watchdog thread; a lost cytosol particle is reported; internal errors
exit 3 with the traceback in error.log; an unwritable or full output and a too-large run.dt_s are
input errors (exit 2) before any work."""
import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from warpdld import driver
from warpdld.cli import main
from warpdld.io.checkpoint import load_checkpoint

SCENE = """
[geometry]
kind = "plates"
box_um = [6.0, 6.0, 5.0]
[flow]
zero_lateral_flux = false
[run]
steps = 60
checkpoint_interval = 1000
seed = 3
[output]
interval = 20
fields = ["stats"]
"""


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SCENE)
    return str(p)


def _run(scene, out, *extra):
    return main(["run", scene, "--out", str(out), "--device", "cpu", *extra])


def test_nan_ends_the_run_with_the_step_and_a_checkpoint_of_the_last_good_report(scene, tmp_path, capsys,
                                                                                  monkeypatch):
    from warpdld.simulation import Simulation

    run = Simulation.run

    def poisoned(self, n):  # a NaN appears in a fluid velocity during the steps 21..40
        run(self, n)
        if self.step_count == 40:
            v = self.state.particle_v.numpy()
            v[np.flatnonzero(self.model.particle_type.numpy() == 0)[5]] = np.nan
            self.state.particle_v.assign(v)

    monkeypatch.setattr(Simulation, "run", poisoned)
    out = tmp_path / "nan"
    assert _run(scene, out) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at step 40" in err[0] and "non-finite velocity" in err[0] and "fluid_outer" in err[0]
    assert "checkpoint of step 20 written" in err[0]
    _, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] == 20
    with h5py.File(out / "out.h5") as f:  # the bad report was not written
        assert list(f["stats/step"][()]) == [20]
    monkeypatch.setattr(Simulation, "run", run)
    assert _run(scene, out, "--resume") == 0
    _, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] == 60


def test_a_stalled_run_ends_with_exit_3_and_the_last_good_checkpoint(scene, tmp_path):
    out = tmp_path / "stall"
    script = textwrap.dedent(f"""
        import sys, time
        from warpdld.simulation import Simulation
        run = Simulation.run
        def stalls(self, n):
            run(self, n)
            if self.step_count >= 40:
                time.sleep(60)  # a kernel that never returns
        Simulation.run = stalls
        from warpdld.cli import main
        sys.exit(main(["run", {scene!r}, "--out", {str(out)!r}, "--device", "cpu", "-o", "run.stall_timeout_s=3"]))
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    line = p.stderr.strip().splitlines()[-1]
    assert "stalled" in line and "after step 20" in line
    _, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] == 20


def test_health_check_names_lost_cytosol_and_non_finite_vertices():
    from warpdld.builder import build
    from warpdld.kernels.particle_types import FLUID_INNER, MEMBRANE
    from warpdld.scene import scene_from_dict
    from warpdld.simulation import Simulation

    scene = scene_from_dict({"geometry": {"kind": "box", "box_um": [12.0, 12.0, 12.0]}, "cells": {"count": 1},
                             "fluid": {"number_density_per_um3": 3.0, "cutoff_um": 1.5}, "run": {"steps": 1}})
    model, state, walls, meta = build(scene, "cpu")
    sim = Simulation(model, state, meta["params"], device="cpu", cells=meta["cells"])
    radius = scene.cell_radius_um
    assert driver.health_problem(sim, radius) is None
    types = model.particle_type.numpy()
    x = state.particle_x.numpy()
    centre = x[types == MEMBRANE].mean(axis=0)
    leaked = x.copy()
    leaked[np.flatnonzero(types == FLUID_INNER)[0]] = centre + np.array([5.9, 0.0, 0.0])  # 1.3 R from the centre
    state.particle_x.assign(leaked)
    assert driver.health_problem(sim, radius) is None  # inside 1.5 R: not counted
    leaked[np.flatnonzero(types == FLUID_INNER)[0]] = centre + np.array([6.0, 6.0, 0.0])  # 8.5 µm, minimum image
    state.particle_x.assign(leaked)
    assert "1 cytosol particle(s) outside the cell" in driver.health_problem(sim, radius)
    bad = x.copy()
    bad[np.flatnonzero(types == MEMBRANE)[7]] = np.inf
    state.particle_x.assign(bad)
    assert "non-finite position" in driver.health_problem(sim, radius) and "membrane" in driver.health_problem(sim, radius)


def test_internal_error_exits_3_with_the_traceback_in_error_log(scene, tmp_path, capsys, monkeypatch):
    from warpdld.simulation import Simulation

    def broken(self, n):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(Simulation, "run", broken)
    out = tmp_path / "bug"
    assert _run(scene, out) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: ZeroDivisionError: a bug" in err[0] and "error.log" in err[0]
    assert "Traceback" in (out / "error.log").read_text()


def test_unwritable_or_full_output_and_a_too_large_dt_are_input_errors(scene, tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert _run(scene, blocker / "out") == 2  # a directory below a file cannot be made
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpdld: --out:") and "a directory path" in err[0]

    class Full:
        free = 1024

    monkeypatch.setattr(driver.shutil, "disk_usage", lambda path: Full)
    out = tmp_path / "full"
    assert _run(scene, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MiB free" in err[0] and not out.exists()
    monkeypatch.undo()

    out = tmp_path / "dt"
    assert _run(scene, out, "-o", "run.dt_s=1e-3") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpdld: run.dt_s: got 0.001, expected 0 (auto) or <=")
    assert not out.exists()


def test_run_dt_s_sets_the_time_step(scene, tmp_path):
    import json

    auto, half = tmp_path / "auto", tmp_path / "half"
    assert _run(scene, auto, "-o", "run.steps=20") == 0
    dt = json.loads(h5py.File(auto / "out.h5").attrs["derived_json"])["dt_s"]
    assert _run(scene, half, "-o", "run.steps=20", "-o", f"run.dt_s={0.5 * dt!r}") == 0
    with h5py.File(half / "out.h5") as f:
        assert json.loads(f.attrs["derived_json"])["dt_s"] == pytest.approx(0.5 * dt, rel=1e-12)
        assert f["stats/time_s"][-1] == pytest.approx(20 * 0.5 * dt, rel=1e-9)


def test_a_full_disk_mid_run_is_one_line_exit_2_and_keeps_the_last_checkpoint(scene, tmp_path, capsys, monkeypatch):
    import errno

    from warpdld.io import checkpoint

    save = checkpoint.save_checkpoint
    calls = []

    def fills_up(path, arrays, meta):
        calls.append(meta["step"])
        if meta["step"] >= 40:
            raise OSError(errno.ENOSPC, "No space left on device")
        save(path, arrays, meta)

    monkeypatch.setattr(driver, "save_checkpoint", fills_up)
    out = tmp_path / "disk"
    assert _run(scene, out, "-o", "run.checkpoint_interval=20") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "last checkpoint is intact" in err[0]
    _, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] == 20 and out.exists()
