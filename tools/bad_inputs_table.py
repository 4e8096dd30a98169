"""Run bad scene files and arguments through the real ``warpdld`` command and write docs/bad_inputs.md.

Each case runs ``python -m warpdld ...`` in a fresh temporary directory holding only its scene file, and
checks the contract: exit code 2, exactly one line on stderr, no traceback, nothing new left in the
directory. The table records the exact line. ``--check`` exits 1 if docs/bad_inputs.md is out of date.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "docs", "bad_inputs.md")

# (what is wrong, scene file text or None, arguments after `python -m warpdld`)
CASES = [
    ("unknown key", "[geometry]\nspacing = 35.0\n", ["run", "bad.toml"]),
    ("unknown section", "[geometri]\nkind = \"dld\"\n", ["run", "bad.toml"]),
    ("string for an integer", "[run]\nsteps = \"100\"\n", ["run", "bad.toml"]),
    ("string for a number", "[fluid]\nviscosity_Pas = \"water\"\n", ["run", "bad.toml"]),
    ("list of the wrong length", "[geometry]\nkind = \"box\"\nbox_um = [10.0, 10.0]\n", ["run", "bad.toml"]),
    ("value not among the choices", "[fluid]\nkernel = \"gaussian\"\n", ["run", "bad.toml"]),
    ("out of range", "[fluid]\ncutoff_um = -1.0\n", ["run", "bad.toml"]),
    ("post wider than its spacing (D ≥ λ)", "[geometry]\npost_diameter_um = 40.0\n", ["run", "bad.toml"]),
    ("row shift not below the spacing (Δλ ≥ λ)", "[geometry]\nrow_shift_um = 35.0\n", ["run", "bad.toml"]),
    ("zero height (h ≤ 0)", "[geometry]\nheight_um = 0.0\n", ["run", "bad.toml"]),
    ("gap inconsistent with λ − D", "[geometry]\ngap_um = 12.0\n", ["run", "bad.toml"]),
    ("periodic box side ≤ 2 cutoffs", "[geometry]\nkind = \"box\"\nbox_um = [2.0, 10.0, 10.0]\n",
     ["run", "bad.toml"]),
    ("cell overlapping the post", "[cells]\ncount = 1\ncenter_um = [17.5, 17.5, 5.0]\n", ["run", "bad.toml"]),
    ("cell through a plate", "[cells]\ncount = 1\ncenter_um = [0.0, 17.5, 2.0]\n", ["run", "bad.toml"]),
    ("missing mesh file", "[cells]\ncount = 1\nmesh = \"rbc.off\"\n", ["run", "bad.toml"]),
    ("shear drive without plates", "[run]\nsteps = 10\n[flow]\ndrive = \"shear\"\nshear_rate_per_s = 100.0\n",
     ["run", "bad.toml"]),
    ("viscosity contrast out of range", "[cells]\ncount = 1\nviscosity_ratio = 50.0\n", ["run", "bad.toml"]),
    ("USD export of nothing (no cell, no particles field)",
     "[geometry]\nkind = \"box\"\nbox_um = [10.0, 10.0, 10.0]\n[run]\nsteps = 10\n[output]\nusd = true\nfields = [\"stats\"]\n",
     ["run", "bad.toml"]),
    ("no run length", "[run]\nsteps = 0\ntime_s = 0.0\n", ["run", "bad.toml"]),
    ("malformed TOML", "[run]\nsteps = = 10\n", ["run", "bad.toml"]),
    ("missing scene file", None, ["run", "nosuch.toml"]),
    ("override of an unknown key", None, ["run", "default", "-o", "run.step=10"]),
    ("override with a bad value", None, ["run", "default", "-o", "run.steps=ten"]),
    ("override without a section", None, ["run", "default", "-o", "steps=10"]),
    ("unknown device", None, ["run", "default", "--device", "gpu"]),
    ("output directory already used", None, ["run", "default", "--device", "cpu", "--out", "."]),
    ("--resume without a run", None, ["run", "default", "--device", "cpu", "--resume", "--out", "none"]),
    ("unknown subcommand", None, ["simulate", "default"]),
    ("missing argument", None, ["run"]),
    ("unknown validation case", None, ["validate", "nosuch", "--device", "cpu"]),
    ("validation option out of range", None, ["validate", "viscosity", "--device", "cpu", "--quick",
                                              "--u-max", "-1"]),
    ("validation switch not 1/0/-1", None, ["validate", "poiseuille", "--device", "cpu", "--quick",
                                            "--match-wall-pressure", "2"]),
    ("missing output file", None, ["export-usd", "nosuch.h5"]),
    ("output file that is not HDF5", "not an HDF5 file\n", ["plot", "bad.toml"]),
    ("seed beyond the device's 32-bit keys", None, ["run", "default", "-o", "run.seed=18446744073709551617"]),
    ("unwritable output directory", None, ["run", "default", "--device", "cpu", "--out", "/proc/warpdld-run"]),
    ("non-finite value in a sweep grid",
     "[sweep]\nscene = \"default\"\n[grid]\nflow.capillary_number = [nan, 0.1]\n",
     ["sweep", "run", "bad.toml", "--workspace", "ws"]),
    ("one sweep key given twice", "[sweep]\nscene = \"default\"\n[grid]\nrun.seed = [1, 2]\n\"run.seed\" = [1, 3]\n",
     ["sweep", "run", "bad.toml", "--workspace", "ws"]),
]


def run_case(scene: str | None, args: list[str]) -> str:
    """The single error line of one case; raises AssertionError if the contract is broken."""
    with tempfile.TemporaryDirectory() as tmp:
        if scene is not None:
            with open(os.path.join(tmp, "bad.toml"), "w", encoding="utf-8") as fh:
                fh.write(scene)
        if "--out" in args and args[args.index("--out") + 1] == ".":
            with open(os.path.join(tmp, "out.h5"), "w") as fh:
                fh.write("an earlier run")
        before = sorted(os.listdir(tmp))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]))  # this checkout
        r = subprocess.run([sys.executable, "-m", "warpdld", *args], cwd=tmp, capture_output=True, text=True,
                           timeout=120, env=env)
        lines = r.stderr.splitlines()
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert len(lines) == 1 and "Traceback" not in r.stderr and not r.stdout, (args, r.stderr)
        assert sorted(os.listdir(tmp)) == before, (args, "left files behind")
        return lines[0]


def table() -> str:
    rows = ["# Bad inputs and the errors they give", "",
            "Generated by `python tools/bad_inputs_table.py`, which runs each case through `python -m warpdld` "
            "in an empty directory holding only `bad.toml` and checks: exit code 2, one line on stderr, no "
            "traceback, nothing left behind.", "",
            "| wrong | bad.toml | command | error line (stderr, exit code 2) |", "|---|---|---|---|"]
    for what, scene, args in CASES:
        line = run_case(scene, args)
        shown = "<br>".join(f"`{s}`" for s in scene.splitlines()) if scene else "–"
        line = line.replace("|", "\\|")
        rows.append(f"| {what} | {shown} | `warpdld {' '.join(args)}` | `{line}` |")
    return "\n".join(rows) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/bad_inputs.md is out of date")
    args = ap.parse_args()
    text = table()
    if args.check:
        current = open(OUT, encoding="utf-8").read() if os.path.exists(OUT) else ""
        return 0 if current == text else 1
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(f"wrote {OUT} ({len(CASES)} cases)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
