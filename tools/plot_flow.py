"""Pictures of a DLD flow field: the mid-plane velocity and the gap profile with its first stream.

Usage: python3 tools/plot_flow.py OUT.h5 [--docs DIR]
OUT.h5: written by ``warpdld validate stream-width --h5 OUT.h5`` (or a run with the same groups):
``/fields/flow_field`` (velocity_um_s, density_per_um3, origin_um, bin_um) and ``/fields/gap_profile``
(interpolated: velocity_um_s, weight, origin_um, bin_um); the last row is plotted. Writes
DIR/dld_midplane_velocity.png and DIR/dld_gap_profile.png (DIR: docs/ of the repository by default).
"""
import argparse
import json
import os

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from warpdld.analysis.flow import GridField, first_stream_width, gap_profile, inglis_critical_diameter  # noqa: E402


def read_field(f: h5py.File, name: str) -> GridField:
    g = f[f"fields/{name}"]
    v = g["velocity_um_s"][-1].astype(np.float64)
    bin_um = g["bin_um"][-1]
    count = (g["density_per_um3"][-1] * np.prod(bin_um) if "density_per_um3" in g else g["weight"][-1]).astype(float)
    return GridField(g["origin_um"][-1], bin_um, count, v, int(g["samples"][-1]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("h5")
    ap.add_argument("--docs", default=os.path.join(os.path.dirname(__file__), "..", "docs"))
    args = ap.parse_args()
    with h5py.File(args.h5, "r") as f:
        config = json.loads(f.attrs["config_json"])
        cell, gap = read_field(f, "flow_field"), read_field(f, "gap_profile")
    geo = config["geometry"]
    lam, diameter, shift = geo["spacing_um"], geo["post_diameter_um"], geo["row_shift_um"]
    g = lam - diameter

    nz = cell.count.shape[2]
    mid = cell.velocity[:, :, nz // 2 - 1:nz // 2 + 1].mean(axis=2)
    x, y = cell.centres(0), cell.centres(1)
    # bins cut by the post hold few particles whose mean is noise: show only bins with at least a
    # quarter of the median sample count (the rest, and the post itself, blank)
    samples = cell.count[:, :, nz // 2 - 1:nz // 2 + 1].sum(axis=2)
    sparse = samples < 0.25 * np.median(samples[samples > 0])
    mid[sparse] = np.nan
    speed = np.hypot(mid[..., 0], mid[..., 1])
    fig, ax = plt.subplots(figsize=(6.2, 5.2))
    im = ax.pcolormesh(x, y, speed.T, shading="auto", cmap="viridis")
    step = max(1, len(x) // 18)
    ax.quiver(x[::step], y[::step], mid[::step, ::step, 0].T, mid[::step, ::step, 1].T, color="w", scale_units="xy",
              angles="xy", scale=np.nanmax(speed) / (step * cell.bin_um[0]))
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(0.5 * lam + 0.5 * diameter * np.cos(t), 0.5 * lam + 0.5 * diameter * np.sin(t), "w-", lw=1)
    ax.axvline(0.5 * lam, color="r", ls=":", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [µm] (flow)")
    ax.set_ylabel("y [µm]")
    ax.set_title(f"mid-plane velocity, Δλ = {shift:g} µm ({cell.samples} samples)")
    fig.colorbar(im, ax=ax, label="|u| [µm/s]")
    fig.tight_layout()
    fig.savefig(os.path.join(args.docs, "dld_midplane_velocity.png"), dpi=130)

    prof = gap_profile(gap)
    eps = shift / lam
    beta = first_stream_width(prof.edges_um, prof.flux * np.diff(prof.edges_um), eps)
    s = prof.centres_um
    fig, ax = plt.subplots(figsize=(6.2, 4.2))
    mean_flux = np.sum(prof.flux * np.diff(prof.edges_um)) / g
    ax.plot(s, prof.flux / mean_flux, "o-", ms=3, label="flux per width, height-integrated (simulation)")
    ax.plot(s, 6 * s * (g - s) / g**2, "k--", lw=1, label="parabola of the same flux")
    ax.plot(s, prof.midplane_u / np.max(prof.midplane_u) * np.max(prof.flux / mean_flux), "s", ms=2.5, alpha=0.6,
            label="mid-plane u_x (scaled)")
    ax.axvspan(0, beta, color="orange", alpha=0.3, label=f"first stream: 2β = {2 * beta:.2f} µm")
    ax.axvline(0.5 * inglis_critical_diameter(g, eps), color="k", ls=":", lw=1,
               label=f"Inglis parabolic: 2β = {inglis_critical_diameter(g, eps):.2f} µm")
    ax.set_xlabel("distance from the post top across the gap [µm]")
    ax.set_ylabel("flux / mean flux")
    ax.set_title(f"gap profile at x = λ/2, Δλ = {shift:g} µm (ε = {eps:.3f})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(args.docs, "dld_gap_profile.png"), dpi=130)


if __name__ == "__main__":
    main()
