"""Pictures of one cell's trajectory: centroid path, θ, θ_D, a/a0 and W_eff against time.

Usage: python3 tools/plot_cell.py OUT.h5 [--png PATH] [--title TEXT]
OUT.h5: a `warpdld run` output with ``/fields/cell/vertices_um`` and ``/static/cell/triangles`` (the
time axis from ``/stats/time_s`` when present, else step × dt_s of ``derived_json``), or an .npz
with ``vertices`` [T, n, 3] µm, ``steps`` [T], ``triangles`` and ``dt_s``. The quantities are those
of ``warpdld.analysis.dld_cell.cell_dynamics`` (definitions there). Writes PATH (default
docs/cell_dynamics.png).
"""
import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from warpdld.analysis.dld_cell import cell_dynamics  # noqa: E402


def read_trajectory(path: str):
    """(vertices [T, n, 3] µm, triangles [n_tri, 3], time [T] s)."""
    if path.endswith(".npz"):
        with np.load(path) as d:
            return d["vertices"].astype(np.float64), d["triangles"], d["steps"] * float(d["dt_s"])
    import h5py

    with h5py.File(path, "r") as f:
        vertices = f["fields/cell/vertices_um"][()].astype(np.float64)
        steps = f["fields/cell/step"][()]
        triangles = f["static/cell/triangles"][()]
        dt_s = json.loads(f.attrs["derived_json"])["dt_s"]
    return vertices, triangles, steps * dt_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path")
    ap.add_argument("--png", default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  "docs", "cell_dynamics.png"))
    ap.add_argument("--title", default="")
    args = ap.parse_args(argv)
    if not os.path.isfile(args.path):
        print(f"plot_cell: path: got {args.path}, expected an output .h5 or .npz file", file=sys.stderr)
        return 2
    vertices, triangles, t = read_trajectory(args.path)
    if len(vertices) < 2:
        print(f"plot_cell: path: got {len(vertices)} cell frame(s), expected at least 2", file=sys.stderr)
        return 2
    dyn = cell_dynamics(vertices, triangles)
    t_ms = 1e3 * np.asarray(t, float)
    fig, ax = plt.subplots(2, 3, figsize=(12, 6.5))
    c = dyn.centroid
    ax[0, 0].plot(c[:, 0], c[:, 1], "-", lw=1)
    ax[0, 0].plot(c[0, 0], c[0, 1], "o", label="start")
    ax[0, 0].set(xlabel="x [µm] (unwrapped)", ylabel="y [µm] (unwrapped)", title="centroid path")
    ax[0, 0].set_aspect("equal", adjustable="datalim")
    ax[0, 0].legend(fontsize=8)
    for a, y, label in ((ax[0, 1], dyn.theta_deg, "θ [°] (inclination)"), (ax[0, 2], dyn.theta_d_deg, "θ_D [°] (tank-treading)"),
                        (ax[1, 0], dyn.phi_deg, "Φ [°] (tilt)"), (ax[1, 1], dyn.a_ratio, "a/a0"),
                        (ax[1, 2], dyn.w_eff, "W_eff = bc/(b0 c0)")):
        a.plot(t_ms, y, "-", lw=1)
        a.set(xlabel="t [ms]", ylabel=label)
    fig.suptitle(args.title or f"cell dynamics: {os.path.basename(args.path)} ({len(t_ms)} frames)")
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
