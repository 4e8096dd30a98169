"""Bad scene values, meshes, flow caches and resume folders: an InputError naming the key, exit 2 with
one stderr line, and nothing written (no new directory or file, an existing folder unchanged)."""
import hashlib
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from warpdld import driver
from warpdld.builder import check_scene
from warpdld.cli import main
from warpdld.errors import InputError
from warpdld.scene import MAX_SEED, MAX_STEPS, load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HUGE = "99999999999999999999999"
# a small plates flow (540 particles) and the audit's tiny DLD cell scene
PLATES = """[geometry]
kind = "plates"
box_um = [6.0, 6.0, 5.0]
[fluid]
number_density_per_um3 = 3.0
cutoff_um = 1.5
[flow]
zero_lateral_flux = false
[run]
steps = 2
checkpoint_interval = 1
device = "cpu"
[output]
interval = 1
fields = ["stats"]
"""
TINY_CELL = """[geometry]
spacing_um = 16.0
post_diameter_um = 5.0
[fluid]
number_density_per_um3 = 3.0
cutoff_um = 1.5
[cells]
count = 1
center_um = [0.0, 8.0, 5.0]
[flow]
capillary_number = 0.1
prerun_steps = 60
[run]
steps = 2
device = "cpu"
"""


@pytest.fixture
def files(tmp_path):
    """Scene files and bad meshes in tmp_path."""
    (tmp_path / "plates.toml").write_text(PLATES)
    (tmp_path / "tiny.toml").write_text(TINY_CELL)
    (tmp_path / "garbage.obj").write_text("garbage not an obj mesh @@@\n")
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    np.savez(tmp_path / "badmesh.npz", foo=np.zeros(3))
    return tmp_path


def error_of(path, *overrides) -> InputError:
    with pytest.raises(InputError) as e:
        check_scene(load_scene(str(path), list(overrides)))
    return e.value


@pytest.mark.parametrize("override, key", [
    (f"run.seed={MAX_SEED + 1}", "run.seed"), ("run.seed=18446744073709551617", "run.seed"),
    (f"run.steps={MAX_STEPS + 1}", "run.steps"), (f"run.rows={HUGE}", "run.rows"),
    (f"run.checkpoint_interval={HUGE}", "run.checkpoint_interval"), (f"output.interval={HUGE}", "output.interval"),
    (f"output.usd_interval={HUGE}", "output.usd_interval"), (f"flow.prerun_steps={HUGE}", "flow.prerun_steps"),
    (f"output.flow_average_start_step={HUGE}", "output.flow_average_start_step"),
    ("run.dt_s=1" + "0" * 400, "run.dt_s"),  # an integer beyond the float range
    ("run.time_s=1e12", "run.time_s"),  # more steps than the step counter holds
    ("run.dt_s=1.0", "run.dt_s"), ("flow.body_force_pN=1e300", "flow.body_force_pN"),
    ("flow.target_umax_um_s=1e12", "flow.target_umax_um_s"),
])
def test_out_of_range_values_name_their_key_and_bound(files, override, key):
    e = error_of(files / "tiny.toml", override)
    assert e.key == key
    if key in ("run.seed", "run.steps"):
        assert "<= 2147483647 (" in e.allowed


def test_largest_integers_and_a_forced_fast_flow_are_accepted(files):
    check_scene(load_scene(str(files / "tiny.toml"), [f"run.seed={MAX_SEED}", f"run.steps={MAX_STEPS}"]))
    # 1 pN, 58 times the design force: Re 15, Ma 0.47, refused unless forced; 100 pN is supersonic
    assert "or run.force = true" in error_of(files / "tiny.toml", "flow.body_force_pN=1").allowed
    check_scene(load_scene(str(files / "tiny.toml"), ["flow.body_force_pN=1", "run.force=true"]))
    assert "Ma < 1" in error_of(files / "tiny.toml", "flow.body_force_pN=100", "run.force=true").allowed


@pytest.mark.parametrize("mesh, expected", [
    ("garbage.obj", "a non-empty triangulation"), ("badmesh.npz", "arrays vertices, stress_free and triangles"),
    ("tri.obj", "a closed, consistently oriented manifold"),
])
def test_bad_mesh_contents_name_the_file(files, mesh, expected):
    with pytest.raises(InputError) as e:
        load_scene(str(files / "tiny.toml"), [f"cells.mesh={files / mesh}"])
    assert e.value.key == "cells.mesh" and e.value.value == str(files / mesh) and expected in e.value.allowed
    # a flow-only scene does not read the mesh it names
    load_scene(str(files / "tiny.toml"), [f"cells.mesh={files / mesh}", "cells.count=0"])


def test_an_unwritable_flow_cache_is_refused_before_the_output_dir(files):
    (files / "fc").write_text("x")
    scene = load_scene(str(files / "tiny.toml"))
    for bad in (files / "fc", files / "fc" / "sub", "/proc/warpdld_fc"):
        with pytest.raises(InputError) as e:
            driver.run_scene(scene, str(files / "runs" / "tiny"), "cpu", False, flow_cache=str(bad))
        assert e.value.key == "--flow-cache"
    assert not (files / "runs").exists()


def test_input_error_after_the_output_dir_removes_every_level_it_made(files, monkeypatch):
    def refuse(*args, **kwargs):
        raise InputError("run.force", False, "true to start with Re = 9 >= 0.3")

    monkeypatch.setattr("warpdld.builder.build_run", refuse)
    (files / "runs").mkdir()
    (files / "runs" / "other").mkdir()  # a shared parent that holds another run stays
    for out, gone in ((files / "a" / "b" / "c", files / "a"), (files / "runs" / "x", files / "runs" / "x")):
        with pytest.raises(InputError):
            driver.run_scene(load_scene(str(files / "plates.toml")), str(out), "cpu", False)
        assert not gone.exists()
    assert (files / "runs" / "other").is_dir()


def snapshot(folder) -> dict:
    return {p: hashlib.sha256(open(os.path.join(folder, p), "rb").read()).hexdigest()
            for p in sorted(os.listdir(folder))}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished two-step run of the plates scene."""
    d = tmp_path_factory.mktemp("finished")
    (d / "plates.toml").write_text(PLATES)
    assert main(["run", str(d / "plates.toml"), "--out", str(d / "o")]) == 0
    return d


@pytest.mark.parametrize("damage", ["text", "truncated", "missing", "header"])
def test_resume_from_a_damaged_folder_changes_nothing(finished, tmp_path, capsys, damage):
    o = tmp_path / "o"
    shutil.copytree(finished / "o", o)
    if damage == "text":
        (o / "out.h5").write_text("hi\n")
    elif damage == "truncated":
        (o / "out.h5").write_bytes((finished / "o" / "out.h5").read_bytes()[:3000])
    elif damage == "missing":
        (o / "out.h5").unlink()
    else:  # a valid checksum over a header that is not JSON
        from warpdld.io.checkpoint import MAGIC

        body = MAGIC + (8).to_bytes(8, "little") + b"not json"
        (o / "checkpoint.ckpt").write_bytes(body + hashlib.sha256(body).digest())
    before = snapshot(o)
    capsys.readouterr()
    assert main(["run", str(finished / "plates.toml"), "--out", str(o), "--resume", "-o", "run.steps=4"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("warpdld: " + ("checkpoint" if damage == "header" else "output file"))
    assert snapshot(o) == before


def warpdld_run(cwd, *args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "warpdld", "run", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("args, key", [
    (("-o", "run.seed=18446744073709551617"), "run.seed"),
    (("-o", "run.dt_s=1.0"), "run.dt_s"),
    (("-o", "flow.body_force_pN=1e300"), "flow.body_force_pN"),
    (("-o", "cells.mesh=tri.obj"), "cells.mesh"),
    (("--flow-cache", "fc"), "--flow-cache"),
])
def test_cli_bad_input_is_one_line_and_leaves_nothing(files, args, key):
    (files / "fc").write_text("x")
    before = sorted(os.listdir(files))
    r = warpdld_run(files, "tiny.toml", *args)
    lines = r.stderr.splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"warpdld: {key}: got "), r.stderr
    assert r.stdout == ""
    assert sorted(os.listdir(files)) == before  # no runs/ folder, nothing else
