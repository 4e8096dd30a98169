"""Bad sweep files, damaged workspaces, bad collected CSVs and degenerate design inputs: each is one
``InputError`` naming the key or file (exit 2, one stderr line, nothing written); ``sweep status`` shows a
damaged point as ``corrupt`` and goes on."""
import json
import os
import subprocess
import sys
import tomllib

import pytest

from warpdld.design import design_query
from warpdld.errors import InputError
from warpdld.sweep.results import CORRUPT, point_row, read_collected, status_table, sweep_rows
from warpdld.sweep.spec import load_sweep, toml_value

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEADER = ("point,state,Ca,dlambda_um,C,seed,I_d,mode,u_rbc_over_u_ave,rows,d_far_um,d_close_um,wall_s,Ca_run,"
          "shear_rate_per_s,shear_modulus_uN_m")


def _sweep(tmp_path, body: str) -> str:
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nscene = "default"\n' + body)
    return str(path)


@pytest.mark.parametrize("body, key", [
    ("[grid]\nflow.capillary_number = [nan, 0.1]\n", "grid.flow.capillary_number"),
    ("[set]\nflow.target_umax_um_s = inf\n[grid]\nrun.seed = [1]\n", "set.flow.target_umax_um_s"),
    ("[grid]\ncells.center_um = [[0.0, -inf, 5.0]]\n", "grid.cells.center_um"),
    ("[set]\nrun.seed = 1979-05-27\n[grid]\nflow.capillary_number = [0.1]\n", "set.run.seed"),
    ("[set]\nflow.capillary_number.x = 1\n[grid]\nrun.seed = [1]\n", "set.flow.capillary_number"),
    ('[grid]\nrun.seed = [1, 2]\n"run.seed" = [1, 3]\n', "grid.run.seed"),
    ('[set]\nrun.seed = 1\n"run.seed" = 2\n[grid]\nflow.capillary_number = [0.1]\n', "set.run.seed"),
    ('[grid]\n"run.seed" = [2]\n[grid.run]\nseed = [1]\n', "grid.run.seed"),
    ("[set]\nrun.seed = 1\n[grid]\nrun.seed = [1, 2]\n", "set.run.seed"),
])
def test_bad_sweep_value_names_its_key(tmp_path, body, key):
    with pytest.raises(InputError) as e:
        load_sweep(_sweep(tmp_path, body))
    assert e.value.key == key


@pytest.mark.parametrize("text", ['a"b\\c', "line\nbreak\ttab", "del\x7f", "ünï"])
def test_strings_are_written_as_toml_that_reads_back(text):
    assert tomllib.loads(f"x = {toml_value(text)}")["x"] == text


SCENE = "[geometry]\nrow_shift_um = {dl}\n[flow]\ncapillary_number = {ca}\n[cells]\nviscosity_ratio = 1.0\n" \
        "[run]\nseed = 1\n"


def _point(ws, name, ca=0.05, dl=1.0, mode="DP", scene=None, done=None):
    """A point directory; ``scene`` and ``done`` (text or bytes) replace the good files."""
    d = ws / "points" / name
    d.mkdir(parents=True)
    if done is None:
        done = json.dumps({"summary": {"analysis": {"cell_mode": mode, "cell_I_d": 0.5},
                                       "derived": {"shear_rate_per_s": 100.0, "shear_modulus_uN_m": 0.01 / ca}}})
    for file, data in (("scene.toml", SCENE.format(ca=ca, dl=dl) if scene is None else scene), ("done.json", done)):
        (d / file).write_bytes(data.encode() if isinstance(data, str) else data)
    return str(d)


def _good(ws):
    for ca in (0.05, 0.4):
        _point(ws, f"Ca{ca}_dl1", ca, 1.0, "DP")
        _point(ws, f"Ca{ca}_dl2", ca, 2.0, "ZZ")


@pytest.mark.parametrize("name, kwargs", [
    ("scene.toml", {"scene": "[[[ broken"}),
    ("scene.toml", {"scene": "[run]\nseed = 1\n"}),  # no [flow]
    ("scene.toml", {"scene": b"\xff\xfe"}),
    ("scene.toml", {"scene": SCENE.format(ca='"x"', dl=1.0)}),
    ("done.json", {"done": "{not json"}),
    ("done.json", {"done": b"\xff"}),
    ("done.json", {"done": "[1, 2]"}),
    ("done.json", {"done": '{"summary": 3}'}),
    ("done.json", {"done": '{"summary": {"analysis": {"cell_I_d": "x"}}}'}),
    ("done.json", {"done": '{"summary": {"analysis": {"cell_mode": 7}}}'}),
    ("done.json", {"done": '{"summary": {"derived": {"shear_modulus_uN_m": Infinity}}}'}),
])
def test_damaged_point_is_corrupt_in_status_and_an_error_elsewhere(tmp_path, name, kwargs):
    _good(tmp_path)
    bad = _point(tmp_path, "Ca0.1_dl1", **kwargs)
    with pytest.raises(InputError) as e:
        point_row(bad)
    assert (e.value.key, e.value.value) == ("DIR", os.path.join(bad, name))
    with pytest.raises(InputError):
        sweep_rows(str(tmp_path))
    lines = status_table(str(tmp_path)).splitlines()
    row = next(line for line in lines if line.startswith("Ca0.1_dl1"))
    assert row.split()[1] == CORRUPT and name in row
    assert lines[-1] == f"4 done, 1 {CORRUPT} of 5 points"


def test_cut_attempts_line_is_skipped(tmp_path):
    d = _point(tmp_path, "p")
    os.remove(os.path.join(d, "done.json"))  # not done: its wall time is that of its attempts
    with open(os.path.join(d, "attempts.jsonl"), "w") as fh:
        fh.write('{"start": 1, "end": 5}\n[]\n{"start": 2, "en')
    assert point_row(d)["wall_s"] == 4


def _csv(tmp_path, *rows, header=HEADER):
    path = tmp_path / "s.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return str(path)


GOOD_ROW = "p,done,0.05,1.0,1.0,1,0.5,DP,0.9,,,,1.0,0.05,100.0,0.2"


@pytest.mark.parametrize("row, why", [
    ("p,done,abc,1.0,1.0,1,0.5,DP,0.9,,,,1.0,0.05,100.0,0.2", "line 3: column Ca is 'abc'"),
    ("p,done,0.05,1.0,1.0,1,nan,DP,0.9,,,,1.0,0.05,100.0,0.2", "line 3: column I_d is 'nan'"),
    ("p,done,0.05,1.0,1.0,1,0.5,DP", "line 3: not as many cells"),
    (GOOD_ROW + ",extra", "line 3: not as many cells"),
    ("p,done,0.05,1.0,,1,0.5,DP,0.9,,,,1.0,0.05,100.0,0.2", "line 3: a point with a mode"),
])
def test_bad_collected_csv_names_file_line_and_column(tmp_path, row, why):
    path = _csv(tmp_path, GOOD_ROW, row)
    with pytest.raises(InputError) as e:
        read_collected(path)
    assert (e.value.key, e.value.value) == ("DIR", path) and why in e.value.allowed


def test_collected_csv_not_utf8_and_extra_text_column(tmp_path):
    path = tmp_path / "b.csv"
    path.write_bytes(b"\xff\xfegarbage")
    with pytest.raises(InputError) as e:
        read_collected(str(path))
    assert e.value.value == str(path) and "UTF-8" in e.value.allowed
    rows = read_collected(_csv(tmp_path, GOOD_ROW + ",a note", header=HEADER + ",comment"))
    assert rows[0]["comment"] == "a note" and rows[0]["Ca"] == 0.05


ROWS = [{"point": f"p{ca}_{dl}", "Ca": ca, "dlambda_um": dl, "C": 1.0, "mode": mode, "shear_rate_per_s": 100.0,
         "shear_modulus_uN_m": 0.01 / ca} for ca in (0.05, 0.4) for dl, mode in ((1.0, "DP"), (2.0, "ZZ"))]


@pytest.mark.parametrize("kwargs, key, value", [
    ({"ca": (float("inf"), 0.2)}, "--ca", float("inf")),
    ({"ca": (0.1, float("nan"))}, "--ca", None),
    ({"ca": (0.0, 0.2)}, "--ca", 0.0),
    ({"ca": (0.1, -1.0)}, "--ca", -1.0),
    ({"shear_moduli_uN_m": (float("inf"), 2.0)}, "--shear-modulus", float("inf")),
    ({"shear_moduli_uN_m": (1e-320, 2.0)}, "--shear-modulus", 1e-320),  # Ca·µ / µ overflows
])
def test_design_refuses_non_finite_or_non_positive_inputs(kwargs, key, value):
    with pytest.raises(InputError) as e:
        design_query(ROWS, **kwargs)
    assert e.value.key == key and (value is None or e.value.value == value)


def test_design_errors_name_the_source():
    with pytest.raises(InputError) as e:
        design_query([dict(r, mode=None) for r in ROWS], ca=(0.1, 0.2), source="ws")
    assert (e.value.key, e.value.value) == ("DIR", "ws")
    with pytest.raises(InputError, match="Ca > 0") as e:
        design_query([dict(ROWS[0], Ca=-0.05), *ROWS[1:]], ca=(0.1, 0.2), source="s.csv")
    assert e.value.value == "s.csv"


def _cli(*args, cwd):
    p = subprocess.run([sys.executable, "-m", "warpdld", *args], cwd=cwd, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=REPO), timeout=300)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("args, fragment", [
    (("sweep", "run", "sweep.toml", "--device", "cpu", "--workspace", "wsp"), "grid.flow.capillary_number: got nan"),
    (("design", "ws", "--ca", "inf", "0.2", "--json"), "--ca: got inf"),
    (("design", "ws", "--shear-modulus", "1e-320", "2"), "--shear-modulus: got 1e-320"),
    (("design", "bad", "--ca", "0.1", "0.2"), "bad/points/Ca0.1_dl1/scene.toml"),
    (("design", "s.csv", "--ca", "0.1", "0.2"), "line 2: column Ca is 'abc'"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, fragment):
    _sweep(tmp_path, "[grid]\nflow.capillary_number = [nan, 0.1]\n")
    _good(tmp_path / "ws")
    _point(tmp_path / "bad", "Ca0.1_dl1", scene="[[[ broken")
    _csv(tmp_path, GOOD_ROW.replace("0.05", "abc", 1))
    before = sorted(os.listdir(tmp_path))
    rc, out, err = _cli(*args, cwd=tmp_path)
    assert rc == 2 and out == "" and len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("warpdld: ") and fragment in err
    assert sorted(os.listdir(tmp_path)) == before  # no workspace, no half-written file


def test_cli_status_of_a_damaged_workspace_prints_the_table(tmp_path):
    _good(tmp_path / "ws")
    _point(tmp_path / "ws", "Ca0.1_dl1", done="{not json")
    rc, out, err = _cli("sweep", "status", "ws", cwd=tmp_path)
    assert rc == 0 and err == ""
    assert out.splitlines()[-1] == f"4 done, 1 {CORRUPT} of 5 points" and "done.json" in out
