"""Outputs that cannot be written and output files that are damaged: exit 2, one stderr line naming the
option or file, checked before any work, nothing left behind (no temporary file, no new directory)."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from warpdld.cli import main
from warpdld.io.h5 import SCHEMA

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = {"output": {"interval": 10}, "geometry": {"kind": "plates", "box_um": [5.0, 5.0, 5.0]}}
CSV = ("point,state,Ca,dlambda_um,C,seed,I_d,mode,u_rbc_over_u_ave\n"
       "a,done,0.05,1.0,1.0,1,0.5,DP,0.9\nb,done,0.05,2.0,1.0,1,0.5,ZZ,0.9\n")
SWEEP = '[sweep]\nscene = "default"\n[grid]\nrun.seed = [1, 2]\n'
needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")


def write_out_h5(path, config=CONFIG, derived_json=None, drop=()):
    """The smallest output file the export and plot commands accept: a cell of one triangle, 2 frames."""
    with h5py.File(path, "w") as f:
        f.attrs.update(schema=SCHEMA, config_json=json.dumps(config), units_json="{}",
                       derived_json=derived_json or json.dumps({"dt_s": 1e-6}))
        f["static/cell/triangles"] = np.array([[0, 1, 2]], np.int32)
        f["fields/cell/step"] = np.array([10, 20], np.int64)
        f["fields/cell/vertices_um"] = np.zeros((2, 3, 3), np.float32)
        for name in drop:
            del f[name]
    return str(path)


def listing(root):
    return sorted(os.path.relpath(os.path.join(d, n), root) for d, ds, fs in os.walk(root) for n in ds + fs)


def one_line(capsys, rc, key):
    """The error of an in-process ``main`` call: exit 2 (not 3: no internal error), one line naming ``key``."""
    captured = capsys.readouterr()
    assert rc == 2, captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"warpdld: {key}: got "), captured.err
    return lines[0]


@pytest.fixture
def files(tmp_path, monkeypatch):
    """cwd = tmp_path/work holding a regular file ``f``, and inputs (a good out.h5, a sweep CSV, an empty
    workspace, a sweep file) outside it, so that the listing of ``work`` shows anything left behind."""
    inputs = tmp_path / "in"
    (inputs / "ws" / "points").mkdir(parents=True)
    (inputs / "sweep.csv").write_text(CSV)
    (inputs / "sweep.toml").write_text(SWEEP)
    work = tmp_path / "work"
    work.mkdir()
    (work / "f").write_text("x")
    monkeypatch.chdir(work)
    return {"h5": write_out_h5(inputs / "out.h5"), "csv": str(inputs / "sweep.csv"), "ws": str(inputs / "ws"),
            "sweep": str(inputs / "sweep.toml"), "work": str(work)}


# (the command up to its output option, a name for the path, what the path is: "file" or "dir")
OUTPUTS = [
    (("export-usd", "{h5}", "--out"), "x.usda", "file"),
    (("export-xdmf", "{h5}", "--out"), "x.xdmf", "file"),
    (("sweep", "collect", "{ws}", "--out"), "x.csv", "file"),
    (("plot", "{h5}", "--out"), "p", "dir"),
    (("plot", "modes", "{csv}", "--out"), "p", "dir"),
    (("sweep", "plot", "{csv}", "--out"), "p", "dir"),
    (("sweep", "run", "{sweep}", "--device", "cpu", "--workspace"), "ws", "dir"),
]


WHERE = {"file": ("proc", "under_file", "no_parent", "wrong_kind", "empty"),
         "dir": ("proc", "under_file", "wrong_kind", "empty")}  # a directory's missing parents are made


@pytest.mark.parametrize("args, name, kind, where", [(a, n, k, w) for a, n, k in OUTPUTS for w in WHERE[k]],
                         ids=[f"{' '.join(a[:2])}-{w}" for a, _, k in OUTPUTS for w in WHERE[k]])
def test_an_output_path_that_cannot_be_written_is_one_line_and_leaves_nothing(files, capsys, args, name, kind,
                                                                              where):
    if where == "proc" and not os.path.isdir("/proc/self"):
        pytest.skip("needs Linux /proc")
    if where == "wrong_kind":  # a directory where a file goes, a file where a directory goes
        os.mkdir(name) if kind == "file" else open(name, "w").close()
    path = {"proc": f"/proc/{name}", "under_file": f"f/{name}", "no_parent": f"nodir/{name}",
            "wrong_kind": name, "empty": ""}[where]
    before = listing(files["work"])
    line = one_line(capsys, main([a.format(**files) for a in args] + [path]), args[-1])
    assert repr(path) in line
    assert listing(files["work"]) == before


def test_the_check_comes_before_the_work(files, monkeypatch, capsys):
    pytest.importorskip("scipy")  # else validate stops earlier, at its missing extra
    from warpdld.validate import walls

    def no_work(*a, **k):
        raise AssertionError("the case ran before its --h5 was checked")

    monkeypatch.setattr(walls, "build", no_work)  # an internal error (exit 3) if the case started
    args = ["validate", "couette", "--quick", "--device", "cpu", "--steps", "2", "--h5"]
    one_line(capsys, main(args + ["f/x.h5"]), "--h5")
    one_line(capsys, main(args + ["f"]), "--h5")  # exists: the case writes a new file
    if os.path.isdir("/proc/self"):
        one_line(capsys, main(args + ["/proc/x.h5"]), "--h5")


@needs_proc
def test_unwritable_out_end_to_end_has_no_traceback(files):
    env = dict(os.environ, PYTHONPATH=REPO)
    for args in (["export-usd", files["h5"], "--out", "/proc/x.usda"], ["plot", files["h5"], "--out", "f/p"]):
        r = subprocess.run([sys.executable, "-m", "warpdld", *args], capture_output=True, text=True, env=env,
                           timeout=120)
        assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.splitlines()) == 1 and r.stderr.startswith("warpdld: --out: got "), r.stderr
    assert listing(files["work"]) == ["f"]


def test_a_failed_xdmf_write_leaves_no_temporary_file(files, monkeypatch, capsys):
    def full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    assert main(["export-xdmf", files["h5"], "--out", "x.xdmf"]) == 2
    assert capsys.readouterr().err == "warpdld: --out: could not write x.xdmf (No space left on device)\n"
    assert listing(files["work"]) == ["f"]


def _only_schema(path):
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = SCHEMA
    return str(path)


def _truncated(path):
    data = open(write_out_h5(path), "rb").read()
    path.write_bytes(data[:len(data) // 2])
    return str(path)


DAMAGED = {  # name → (make the file in tmp_path, what the message says)
    "truncated": (_truncated, "it cannot be read"),
    "schema_only": (_only_schema, "its attribute config_json is missing"),
    "bad_json": (lambda p: write_out_h5(p, derived_json="{nope"), "its attribute derived_json is not a JSON object"),
    "json_lacks_dt": (lambda p: write_out_h5(p, derived_json="{}"), "an entry is missing: dt_s"),
    "no_frames": (lambda p: write_out_h5(p, drop=("fields/cell/vertices_um",)), "an entry is missing"),
}


@pytest.mark.parametrize("damage", DAMAGED)
@pytest.mark.parametrize("command, key", [("export-usd", "OUT.h5"), ("export-xdmf", "OUT.h5"), ("plot", "RUN.h5")])
def test_a_damaged_output_file_is_one_line(tmp_path, monkeypatch, capsys, damage, command, key):
    make, says = DAMAGED[damage]
    h5 = make(tmp_path / "out.h5")
    monkeypatch.chdir(tmp_path)
    out = {"export-usd": "x.usda", "export-xdmf": "x.xdmf", "plot": "p"}[command]
    line = one_line(capsys, main([command, h5, "--out", out]), key)
    assert "a complete warpdld output file" in line and says in line, line
    assert listing(tmp_path) == ["out.h5"]


@pytest.mark.parametrize("args, key, says", [
    (["export-usd", "{h5}", "--out", "x.txt"], "--out", "a USD file: .usda, .usd, .usdc"),
    (["export-usd", "{h5}", "--out", "x.usda", "--every", "99999999999999999999999"], "--every", "an integer in"),
    (["sweep", "run", "{sweep}", "--device", "cpu", "--workspace", "ws", "--workers", "1000000000"], "--workers",
     "an integer in [1, 1024]"),
    (["run", "default", "--device", "cpu", "--out", ""], "--out", "a directory path (not empty)"),
    (["validate", "neighbours", "--quick", "--device", "cpu", "--seed", "-1"], "--seed", "an integer in [0, "),
])
def test_out_of_range_arguments_are_one_line(files, capsys, args, key, says):
    line = one_line(capsys, main([a.format(**files) for a in args]), key)
    assert says in line
    assert listing(files["work"]) == ["f"]


def test_validate_list_refuses_extra_arguments(capsys):
    assert main(["validate", "--list", "--bogus"]) == 2
    assert capsys.readouterr().err == "warpdld validate --list: unrecognized arguments: --bogus\n"
