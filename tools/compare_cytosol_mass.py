"""The same cell run with the two cytosol mass modes (``cells.cytosol_mass``: "matched" and "solvent"),
for the same physical time, and how far their cell tracks part: the check that the matched mode's
heavier cell (docs/cells.md, "The time step at C > 1") follows the same path.

    python3 tools/compare_cytosol_mass.py scenes/dld_rbc.toml --device cuda:0 --time-s 0.07 \
        --out /tmp/cmp -o cells.viscosity_ratio=5 -o flow.capillary_number=0.05

Each mode is one ``warpdld run`` (its own flow-only pre-run: the modes' time steps differ) to
``OUT/<mode>``, reporting every ``--report-s`` of physical time. Prints one JSON line per mode (dt,
steps, wall time, the cell's last centre and mean u_x) and one comparing the tracks: the solvent run's
centre interpolated at the matched run's report times, the largest |Δx| and |Δy| [µm] and the last Δy.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

MODES = ("matched", "solvent")


def step_of(scene_path: str, overrides: list[str], mode: str) -> float:
    """dt [s] of the scene in ``mode`` (the builder's choice, host arithmetic)."""
    from warpdld.builder import fluid_parameters, step_parameters
    from warpdld.scene import load_scene

    scene = load_scene(scene_path, [*overrides, f'cells.cytosol_mass="{mode}"'])
    params, units, report = fluid_parameters(scene)
    return step_parameters(scene, params, units, dict(report)).dt * units.time_s


def track(path: str) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        s = f["stats"]
        return {k: s[k][()] for k in ("time_s", "cell_x_um", "cell_y_um", "mean_vx_um_s")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--time-s", type=float, required=True, help="physical time of each run [s]")
    ap.add_argument("--report-s", type=float, default=0.0, help="report interval [s] (0: time_s / 20)")
    ap.add_argument("--out", required=True, help="a new directory: OUT/matched and OUT/solvent")
    ap.add_argument("-o", "--override", action="append", default=[], help="KEY=VALUE for both runs")
    args = ap.parse_args(argv)
    if not args.time_s > 0.0 or not args.report_s >= 0.0:
        print(f"compare_cytosol_mass: --time-s {args.time_s} (> 0), --report-s {args.report_s} (>= 0)", file=sys.stderr)
        return 2
    if os.path.exists(args.out):
        print(f"compare_cytosol_mass: --out {args.out}: expected a new directory", file=sys.stderr)
        return 2
    report_s = args.report_s or args.time_s / 20.0
    rows = {}
    for mode in MODES:
        dt = step_of(args.scene, args.override, mode)
        interval = max(1, int(round(report_s / dt)))
        out = os.path.join(args.out, mode)
        cmd = [sys.executable, "-m", "warpdld", "run", args.scene, "--device", args.device, "--out", out,
               "--flow-cache", os.path.join(args.out, "flows")]
        for o in [*args.override, f'cells.cytosol_mass="{mode}"', f"run.time_s={args.time_s}",
                  f"output.interval={interval}", "output.usd=false"]:
            cmd += ["-o", o]
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode
        if rc != 0:
            print(f"compare_cytosol_mass: the {mode} run exited {rc} ({' '.join(cmd)})", file=sys.stderr)
            return rc
        t = track(os.path.join(out, "out.h5"))
        rows[mode] = t
        print(json.dumps({"mode": mode, "dt_s": dt, "steps": int(round(args.time_s / dt)), "interval": interval,
                          "wall_s": round(time.perf_counter() - t0, 1), "last_time_s": float(t["time_s"][-1]),
                          "cell_x_um": float(t["cell_x_um"][-1]), "cell_y_um": float(t["cell_y_um"][-1]),
                          "mean_vx_um_s": float(np.mean(t["mean_vx_um_s"]))}), flush=True)
    m, s = rows["matched"], rows["solvent"]
    times = m["time_s"][m["time_s"] <= s["time_s"][-1]]
    dx = np.interp(times, s["time_s"], s["cell_x_um"]) - np.interp(times, m["time_s"], m["cell_x_um"])
    dy = np.interp(times, s["time_s"], s["cell_y_um"]) - np.interp(times, m["time_s"], m["cell_y_um"])
    print(json.dumps({"compared_reports": int(len(times)), "max_abs_dx_um": float(np.abs(dx).max()),
                      "max_abs_dy_um": float(np.abs(dy).max()), "last_dy_um": float(dy[-1]),
                      "path_um": float(m["cell_x_um"][-1] - m["cell_x_um"][0])}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
