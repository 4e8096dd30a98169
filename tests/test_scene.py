"""Scene files: defaults, builtin and example scenes, overrides, and one-line errors for bad input."""
import dataclasses
import glob
import json
import os

import pytest

from warpdld.errors import InputError
from warpdld.scene import (SCENE_NAMES, Scene, field_docs, load_scene, scene_from_dict, scene_to_dict)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# scene files (the sweep files beside them, sweep_*.toml, are another format: tests/test_sweep.py)
EXAMPLES = sorted(p for p in glob.glob(os.path.join(ROOT, "scenes", "*.toml"))
                  if not os.path.basename(p).startswith("sweep_"))


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return str(p)


def error(path_or_name, overrides=()):
    with pytest.raises(InputError) as e:
        load_scene(path_or_name, list(overrides))
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_default_scene_is_the_paper_unit_cell():
    s = load_scene("default")
    assert "default" in SCENE_NAMES
    g = s.geometry
    assert (g.kind, g.spacing_um, g.post_diameter_um, g.gap_um, g.height_um) == ("dld", 35.0, 25.0, 10.0, 10.0)
    assert s.box_um == (35.0, 35.0, 10.0)
    assert s.cells.count == 0 and s.cells.center_um == (0.0, 0.0, 5.0)


@pytest.mark.parametrize("path", EXAMPLES, ids=os.path.basename)
def test_example_scenes_load_and_round_trip(path):
    s = load_scene(path)
    d = scene_to_dict(s)
    assert scene_from_dict(json.loads(json.dumps(d))) == s


def test_example_scene_set():
    assert {os.path.basename(p) for p in EXAMPLES} >= {"dld_flow.toml", "dld_rbc.toml", "poiseuille.toml",
                                                       "periodic_box.toml"}
    assert load_scene(os.path.join(ROOT, "scenes", "dld_flow.toml")).geometry.row_shift_um == 2.4
    assert load_scene(os.path.join(ROOT, "scenes", "dld_rbc.toml")).cells.count == 1


def test_scene_is_frozen():
    s = load_scene("default")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.run.steps = 3


def test_every_field_has_unit_and_doc():
    docs = field_docs()
    assert set(docs) == {"geometry", "fluid", "cells", "flow", "run", "output"}
    for section, rows in docs.items():
        for row in rows:
            assert row["doc"], (section, row["name"])
            assert "unit" in row


def test_overrides_use_toml_values_and_bare_words():
    s = load_scene("default", ["run.steps=10", "fluid.kernel=wendland_c2", "fluid.spin=false",
                               "geometry.row_shift_um=3", 'output.fields=["stats"]'])
    assert s.run.steps == 10 and s.fluid.kernel == "wendland_c2" and s.fluid.spin is False
    assert s.geometry.row_shift_um == 3.0 and isinstance(s.geometry.row_shift_um, float)
    assert s.output.fields == ("stats",)
    assert s.overrides[0] == "run.steps=10"
    box = load_scene("default", ["geometry.kind=box", "geometry.box_um=[10,12,14]"])
    assert box.box_um == (10.0, 12.0, 14.0) and box.cells.center_um == (5.0, 6.0, 7.0)


def test_mesh_path_is_relative_to_the_scene_file(tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "cell.off").write_text("OFF\n0 0 0\n")
    s = load_scene(write(tmp_path, '[cells]\nmesh = "m/cell.off"\n[run]\nsteps = 1\n'))
    assert s.cells.mesh == str(tmp_path / "m" / "cell.off")


@pytest.mark.parametrize("overrides, expected", [
    (["geometry.spacin_um=3"], "geometry.spacin_um: got 3, expected a key of [geometry]; did you mean "
                               "'spacing_um'?"),
    (["geometri.kind=box"], "did you mean 'geometry'?"),
    (["run.steps=abc"], "run.steps: got 'abc', expected an integer >= 0"),
    (["run.steps=1.5"], "run.steps: got 1.5, expected an integer >= 0"),
    (["fluid.spin=1"], "fluid.spin: got 1, expected true or false"),
    (["fluid.cutoff_um=-1"], "fluid.cutoff_um: got -1, expected a number > 0 [µm]"),
    (["fluid.kernel=gauss"], "fluid.kernel: got 'gauss', expected one of 'lucy', 'wendland_c2'"),
    (["fluid.viscosity_Pas=\"water\""], "fluid.viscosity_Pas: got 'water', expected a number > 0 [Pa·s]"),
    (["fluid.bulk_viscosity_ratio=2"], "fluid.bulk_viscosity_ratio: got 2"),
    (["geometry.post_diameter_um=35"], "geometry.post_diameter_um: got 35.0, expected < spacing_um = 35"),
    (["geometry.row_shift_um=35"], "geometry.row_shift_um: got 35.0, expected < spacing_um = 35"),
    (["geometry.height_um=0"], "geometry.height_um: got 0, expected a number > 0 [µm]"),
    (["geometry.gap_um=12"], "geometry.gap_um: got 12.0, expected spacing_um - post_diameter_um = 10"),
    (["geometry.post_shape=triangle"], "geometry.post_shape: got 'triangle', expected one of 'circle'"),
    (["geometry.kind=box"], "geometry.box_um: got [], expected [Lx, Ly, Lz] for kind 'box'"),
    (["geometry.kind=box", "geometry.box_um=[2,10,10]"], "on periodic axis x"),
    (["geometry.box_um=[1,2]"], "geometry.box_um: got [1, 2], expected a list of 0 or 3 numbers"),
    (["geometry.box_um=[30,30,10]"], "geometry.box_um: got [30.0, 30.0, 10.0], expected [] or [λ, λ, h]"),
    (["cells.count=2"], "cells.count: got 2, expected an integer >= 0 and <= 1"),
    (["cells.count=1", "cells.center_um=[17.5,17.5,5]"], "clear of the post"),
    (["cells.count=1", "cells.center_um=[0,17.5,3]"], "clear of the walls at z = 0 and z = 10"),
    (["cells.count=1", "cells.center_um=[0,40,5]"], "inside the box"),
    (["cells.mesh=missing.off"], "cells.mesh: got 'missing.off', expected an existing, readable mesh file"),
    (["cells.mesh=builtin:sphere"], "cells.mesh: got 'builtin:sphere', expected one of 'builtin:rbc_1000'"),
    (["output.fields=[\"stats\",\"movie\"]"], "output.fields: got ['stats', 'movie'], expected a list of "
                                              "strings among"),
    (["output.h5_name=../x.h5"], "output.h5_name"),
    (["output.usd_interval=7"], "output.usd_interval: got 7, expected 0 or a multiple of output.interval"),
    (["run.device=gpu"], "run.device: got 'gpu'"),
    (["run.steps=0"], "run.steps: got 0, expected > 0, or run.time_s > 0 (only a dld cell run"),
    (["geometry.spacing_um=1e30"], "geometry.spacing_um: got 1e+30, expected a domain of at most 2e+08 particles"),
    (["geometry.height_um=1e9"], "geometry.height_um: got 1000000000.0, expected a domain of at most"),
    (["geometry.kind=box", "geometry.box_um=[1e12,10,10]"], "geometry.box_um: got [1000000000000.0, 10.0, 10.0], "
                                                            "expected a domain of at most"),
    (["geometry.post_diameter_um=34.5"], "expected < spacing_um − fluid.cutoff_um = 34 [µm] (a gap wider"),
    (["geometry.height_um=0.5"], "geometry.height_um: got 0.5, expected > fluid.cutoff_um = 1"),
    (["run.rows=-1"], "run.rows: got -1, expected an integer >= 0"),
    (["flow.prerun_steps=1.5"], "flow.prerun_steps: got 1.5, expected an integer >= 0"),
    (["flow.prerun_steps=30"], "flow.prerun_steps: got 30, expected 0 (auto) or >= 60"),
    (["steps=3"], "-o: got 'steps=3', expected section.key=value"),
    (["run.steps"], "-o: got 'run.steps', expected section.key=value"),
    (["run.seed=[1"], "-o: got 'run.seed=[1', expected a TOML value"),
])
def test_bad_values_give_one_line(overrides, expected):
    assert expected in error("default", overrides)


def test_bad_files(tmp_path):
    assert error(str(tmp_path / "nope.toml")).startswith("scene: got '")
    assert "builtin scene (default" in error("nope")
    bad = write(tmp_path, "[run]\nsteps = = 3\n")
    msg = error(bad)
    assert msg.startswith(f"scene: got '{bad}', expected valid TOML") and "line 2" in msg
    assert "a [section] table" in error(write(tmp_path, "run = 3\n", "t.toml"))
    assert "did you mean 'steps'" in error(write(tmp_path, "[run]\nstep = 3\n", "u.toml"))


def test_unreadable_file(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes("# caf\xe9\n".encode("latin-1"))
    assert "a readable UTF-8 TOML file" in error(str(p))
    assert error(str(tmp_path)).startswith("scene: got ")  # a directory


def test_resolved_values_are_stored():
    d = scene_to_dict(load_scene("default", ["run.steps=7"]))
    assert d["geometry"]["gap_um"] == 10.0 and d["geometry"]["box_um"] == [35.0, 35.0, 10.0]
    assert d["cells"]["center_um"] == [0.0, 0.0, 5.0]
    assert d["source"] == "default" and d["overrides"] == ["run.steps=7"]
    assert isinstance(scene_from_dict(d), Scene)


def test_a_dld_cell_run_needs_no_step_limit():
    """It ends at its verdict (run.rows, default 2n); a flow-only run still needs one."""
    s = load_scene("default", ["run.steps=0", "cells.count=1"])
    assert s.run.steps == 0 and s.run.time_s == 0 and s.run.rows == 0 and s.run.verdict
    assert "run.steps" in error("default", ["run.steps=0", "cells.count=1", "geometry.row_shift_um=0"])
