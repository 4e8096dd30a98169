"""The `warpdld run` job: outputs, derived numbers, refusal, bit-exact resume, no data lost on a signal."""
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from warpdld.cli import main
from warpdld.io.checkpoint import load_checkpoint

RUN_AND_OUTPUT = """
[run]
steps = 40
checkpoint_interval = 20
seed = 3
[output]
interval = 20
fields = ["stats", "flow_field"]
flow_average_start_step = 0
"""
SCENE = """
[geometry]
kind = "plates"
box_um = [6.0, 6.0, 5.0]
[flow]
target_umax_um_s = 1000.0
zero_lateral_flux = false
""" + RUN_AND_OUTPUT


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SCENE)
    return str(p)


def _run(scene, out, *extra):
    return main(["run", scene, "--out", str(out), "--device", "cpu", *extra])


def test_run_writes_documented_output(scene, tmp_path):
    out = tmp_path / "a"
    assert _run(scene, out) == 0
    with h5py.File(out / "out.h5") as f:
        assert f.attrs["schema"] == "warpdld/1"
        derived = json.loads(f.attrs["derived_json"])
        for k in ("Re", "Ma", "Ca", "Ca_kappa", "Gamma", "dt_s", "steps_per_post_passage"):
            assert np.isfinite(derived[k])
        assert derived["Re"] < 0.3 and derived["Ma"] < 0.01
        assert json.loads(f.attrs["config_json"])["run"]["steps"] == 40
        assert list(f["stats/step"][()]) == [20, 40]
        assert np.all(np.isfinite(f["stats/temperature_kT"][()]))
        assert np.all(f["stats/inside_solids"][()] == 0)
        assert f["fields/flow_field/velocity_um_s"].shape[0] == 2
        assert "bottom_plate" in f["static/walls"]
        assert f["analysis"].attrs["samples"] > 0
    _, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] == 40


def test_a_run_shorter_than_the_flow_average_says_why_it_has_no_flow_field(scene, tmp_path, capsys):
    out = tmp_path / "short"
    assert _run(scene, out, "-o", "output.flow_average_start_step=1000") == 0
    printed = capsys.readouterr().out
    assert "flow field: none written: its time average starts at step 1000" in printed
    with h5py.File(out / "out.h5") as f:
        assert "flow_field" not in f.get("fields", {})


# a small DLD cell (coarse fluid): the lateral drive's controller sets the body force's y part
DLD_SCENE = """
[geometry]
kind = "dld"
spacing_um = 10.5
post_diameter_um = 7.5
height_um = 4.0
row_shift_um = 0.72
[fluid]
number_density_per_um3 = 3.0
cutoff_um = 1.5
[flow]
target_umax_um_s = 1000.0
""" + RUN_AND_OUTPUT


# a cell in a periodic box of fluid: membrane, bounce counters and lattice offsets must resume too
CELL_SCENE = """
[geometry]
kind = "box"
box_um = [12.0, 12.0, 12.0]
[cells]
count = 1
""" + RUN_AND_OUTPUT.replace('fields = ["stats", "flow_field"]', 'fields = ["stats", "cell"]')


@pytest.mark.parametrize("text", [SCENE, DLD_SCENE, CELL_SCENE], ids=["plates", "dld", "cell"])
def test_resume_equals_uninterrupted_run(text, tmp_path):
    scene = str(tmp_path / "scene.toml")
    open(scene, "w").write(text)
    assert _run(scene, tmp_path / "full") == 0
    assert _run(scene, tmp_path / "part", "-o", "run.steps=20") == 0
    assert _run(scene, tmp_path / "part", "--resume") == 0
    a, _ = load_checkpoint(str(tmp_path / "full" / "checkpoint.ckpt"))
    b, _ = load_checkpoint(str(tmp_path / "part" / "checkpoint.ckpt"))
    assert sorted(a) == sorted(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    if text is DLD_SCENE:
        assert a["model/replica_body_force"][0, 1] != 0.0
    if text is CELL_SCENE:
        assert a["cells/bounce_counters"][0] > 0
    with h5py.File(tmp_path / "full" / "out.h5") as fa, h5py.File(tmp_path / "part" / "out.h5") as fb:
        field = "fields/cell/vertices_um" if text is CELL_SCENE else "fields/flow_field/velocity_um_s"
        for name in ("stats/step", "stats/temperature_kT", field):
            assert np.array_equal(fa[name][()], fb[name][()]), name
        assert list(fb.attrs["resumed_at_steps"]) == [20]


def test_resume_of_another_scene_is_refused(scene, tmp_path, capsys):
    assert _run(scene, tmp_path / "c", "-o", "run.steps=20") == 0
    assert _run(scene, tmp_path / "c", "--resume", "-o", "run.seed=4") == 2
    assert "a checkpoint of this scene" in capsys.readouterr().err


def test_refuses_reynolds_above_limit_and_leaves_nothing(scene, tmp_path, capsys):
    out = tmp_path / "fast"
    # a body force 100x the design one (u_max = 1000 µm/s, Re = 0.1) gives Re ≈ 10
    assert _run(scene, out, "-o", "flow.body_force_pN=1.0") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.force" in err[0] and "Re = " in err[0]
    assert not out.exists()
    assert _run(scene, out, "-o", "flow.body_force_pN=1.0", "-o", "run.force=true", "-o", "run.steps=20") == 0


@pytest.mark.parametrize("key, value", [("Re", 0.45), ("Ma", 0.02)])
def test_refuses_realised_flow_above_limit_and_leaves_nothing(scene, tmp_path, capsys, monkeypatch, key, value):
    """The guard on the numbers the run starts with (for a cell run, the pre-run's measured flow): Re
    or Ma at the limit or above ends in one line naming run.force, exit 2, and no output directory."""
    import warpdld.driver as driver

    derived = driver.derived_numbers
    monkeypatch.setattr(driver, "derived_numbers", lambda *a, **k: {**derived(*a, **k), key: value})
    out = tmp_path / "realised"
    assert _run(scene, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.force" in err[0] and f"{key} = {value:g}" in err[0]
    assert not out.exists()


def test_signal_checkpoints_and_resume_finishes(scene, tmp_path):
    out = tmp_path / "sig"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "warpdld", "run", scene, "--out", str(out), "--device", "cpu",
           "-o", "run.steps=100000", "-o", "output.interval=20", "-o", "run.checkpoint_interval=1000"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    for line in p.stdout:  # wait for the first report, then interrupt
        if line.startswith("step 20/"):
            break
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "checkpoint written" in err
    arrays, meta = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta["step"] >= 20
    with h5py.File(out / "out.h5") as f:
        assert f["stats/step"][-1] <= meta["step"]
    stop = meta["step"] + 20 - meta["step"] % 20
    done = subprocess.run(cmd[:-6] + ["-o", f"run.steps={stop}", "-o", "output.interval=20", "--resume"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    _, meta2 = load_checkpoint(str(out / "checkpoint.ckpt"))
    assert meta2["step"] == stop


def test_rbc_dld_job_runs_with_cell_output_analysis_and_usd(tmp_path):
    """The main job on its paper scene (full-size DLD cell with the 1000-vertex RBC), a few steps on
    the CPU: cell frames, stats, the cell summary and the USD mesh trajectory are written, and nothing
    ends inside the post or the plates."""
    out = tmp_path / "rbc"
    # a 60-step pre-run's u_max is noise (±40 %), which can put Re over the guard: run.force lets it start
    assert main(["run", "scenes/dld_rbc.toml", "--out", str(out), "--device", "cpu", "-o", "run.steps=6",
                 "-o", "output.interval=3", "-o", "flow.prerun_steps=60", "-o", "run.force=true",
                 "--flow-cache", str(tmp_path / "flows")]) == 0
    with h5py.File(out / "out.h5") as f:
        assert f["fields/cell/vertices_um"].shape == (2, 1000, 3)
        assert f["static/cell/triangles"].shape == (1996, 3)
        assert np.all(f["stats/inside_solids"][()] == 0)
        assert np.all(f["stats/cell_volume_deviation"][()] < 0.01)
        derived = json.loads(f.attrs["derived_json"])
        assert derived["Ca"] == pytest.approx(0.1) and derived["inner_fluid_particles"] > 700
        analysis = f["analysis"].attrs
        assert 0.95 < analysis["cell_w_eff_mean"] < 1.05 and "cell_theta_span_deg" in analysis
    usd = (out / "trajectory.usda").read_text()
    assert "def Mesh \"cell\"" in usd


# a small DLD cell with the RBC: the flow-only pre-run, the cell placed into the developed flow
CELL_DLD_SCENE = """
[geometry]
kind = "dld"
spacing_um = 14.0
post_diameter_um = 4.0
height_um = 10.0
row_shift_um = 1.0
[fluid]
number_density_per_um3 = 3.0
cutoff_um = 1.5
[cells]
count = 1
[flow]
target_umax_um_s = 1000.0
capillary_number = 0.1
prerun_steps = 120
[run]
steps = 20
checkpoint_interval = 10
seed = 3
[output]
interval = 10
fields = ["stats", "cell"]
"""


def test_cell_run_uses_the_prerun_flow_for_ca_and_resumes_bit_exactly(tmp_path, capsys):
    """The paper's Ca = γ̇ηD_r/µ with γ̇ = u_max/G and u_max "captured from simulations without RBCs":
    the run develops the flow without the cell, sets µ from the measured u_max, stores requested and
    realised numbers, reuses the cached flow, and a resumed cell run equals the uninterrupted one."""
    scene = str(tmp_path / "scene.toml")
    open(scene, "w").write(CELL_DLD_SCENE)
    cache = str(tmp_path / "flows")
    assert _run(scene, tmp_path / "full", "--flow-cache", cache) == 0
    out = capsys.readouterr().out
    assert "flow-only pre-run round 1" in out and "realised (pre-run)" in out
    with h5py.File(tmp_path / "full" / "out.h5") as f:
        derived = json.loads(f.attrs["derived_json"])
        analysis = dict(f["analysis"].attrs)
    assert derived["flow_measured"] and derived["u_max_requested_um_s"] == pytest.approx(1000.0)
    assert derived["u_max_um_s"] == pytest.approx(analysis["prerun_u_max_um_s"])
    assert derived["U_ave_um_s"] == pytest.approx(analysis["prerun_U_ave_um_s"])
    # µ was set for the requested Ca from the measured u_max: the realised Ca is the requested one
    assert derived["Ca"] == pytest.approx(0.1, rel=1e-9) and derived["Ca_requested"] == 0.1
    shear = derived["u_max_um_s"] / 10.0  # γ̇ = u_max/G
    assert derived["shear_rate_per_s"] == pytest.approx(shear)
    assert derived["shear_modulus_uN_m"] == pytest.approx(shear * 1e-3 * derived["D_r_um"] / 0.1, rel=1e-9)
    assert derived["steps_per_post_passage"] == pytest.approx(14.0 / derived["U_ave_um_s"] / derived["dt_s"])
    assert analysis["cell_rows_target"] == 28 and analysis["cell_rows_crossed"] == 0  # 2n rows, n = 14
    # per-row means are undefined before the first row: neither I_d nor l_ave is stored (None is left out)
    assert "cell_I_d" not in analysis and "cell_l_ave_um" not in analysis
    assert not analysis["cell_verdict_decided"] and 0.0 < analysis["cell_u_rbc_over_U_ave"] < 2.0
    events = [json.loads(line)["event"] for line in open(tmp_path / "full" / "log.jsonl")]
    assert events[0] == "start" and events.count("report") == 2 and events[-1] == "end"
    # each report places the cell: its centroid and its mean u along x since the start, from the track
    reports = [r for r in map(json.loads, open(tmp_path / "full" / "log.jsonl")) if r["event"] == "report"]
    track = load_checkpoint(str(tmp_path / "full" / "checkpoint.ckpt"))[0]["verdict/track"]
    assert len(track) == 3 and (reports[-1]["x_um"], reports[-1]["y_um"]) == (track[-1, 1], track[-1, 2])
    assert reports[-1]["u_rbc_um_s"] == pytest.approx((track[-1, 1] - track[0, 1]) / (track[-1, 0] - track[0, 0]))

    assert _run(scene, tmp_path / "part", "--flow-cache", cache, "-o", "run.steps=10") == 0
    assert "pre-run loaded from" in capsys.readouterr().out
    assert _run(scene, tmp_path / "part", "--flow-cache", cache, "--resume") == 0
    a, _ = load_checkpoint(str(tmp_path / "full" / "checkpoint.ckpt"))
    b, _ = load_checkpoint(str(tmp_path / "part" / "checkpoint.ckpt"))
    assert sorted(a) == sorted(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_a_cell_in_simple_shear_is_summarised_in_the_flow_gradient_plane(tmp_path, capsys):
    """The shear drive's summary: θ of the cell axis in the flow–gradient (x–z) plane, where the
    scene's axis along z reads 90°, and the motion (TU/TT/undecided: 60 steps decide nothing)."""
    out = tmp_path / "shear"
    shear_scene = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenes", "rbc_shear.toml")
    assert main(["run", shear_scene, "--out", str(out), "--device", "cpu", "-o",
                 "geometry.box_um=[12.0, 10.0, 10.0]", "-o", "cells.center_um=[6.0, 5.0, 5.0]", "-o", "run.steps=60",
                 "-o", "run.time_s=0", "-o", "output.interval=15", "-o", "output.usd=false"]) == 0
    printed = capsys.readouterr().out
    assert "cell: motion undecided" in printed and "(flow–gradient plane)" in printed
    with h5py.File(out / "out.h5") as f:
        a = f["analysis"].attrs
        assert a["cell_theta_mean_deg"] == pytest.approx(90.0, abs=1.0)
        assert a["cell_shear_mode"] == "undecided"
