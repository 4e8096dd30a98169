"""``warpdld plot RUN.h5``: PNG figures of one run, after Chien et al.

- ``cell_path.png`` (Fig. 1c): the cell's centroid path, unwrapped, over the post lattice
  (centres (x_p + kλ, y_p + kΔλ + mλ)), with the array direction (slope Δλ/λ, the path of a displaced
  cell) through the first post's top and, if the run stored it (``/analysis`` ``beta_um``), the first
  stream of width β above each post top; the title gives the mode and I_d when the run decided them.
- ``cell_dynamics.png`` (Figs. 6–8): inclination θ, tank-treading angle θ_D, a/a0 and W_eff against
  time, from step 0, with the passages along a post top shaded (:func:`post_distances`); a0, b0, c0
  are the paper's rest semi-axes (4.277, 4.272, 1.442 µm), as in the run's summary.
- ``flow_midplane.png``: the flow field of ``/fields/flow_field`` averaged over its reports, in the
  central bin layer (the mean of the two central ones for an even count): |u| in colour, (u_x, u_y) arrows.

The per-frame quantities come from :mod:`warpdld.analysis.dld_cell`; nothing is recomputed here.
matplotlib (the ``plot`` extra) is imported only inside :func:`plot_run`.
"""
from __future__ import annotations

import os

import h5py
import numpy as np

from .errors import InputError
from .io.h5 import check_output_file, reading
from .io.paths import check_output_path


def plot_run(h5_path: str, out_dir: str | None = None) -> list[str]:
    """Draw the PNGs of ``h5_path`` into ``out_dir`` (default: its folder); returns their paths.

    Raises:
        InputError: not a complete warpdld output file, nothing in it to plot, ``out_dir`` not
            writable, or matplotlib missing.
    """
    meta = check_output_file(h5_path, "RUN.h5")
    if out_dir is None:  # an empty --out is refused, not taken for the default
        out_dir = os.path.dirname(os.path.abspath(h5_path))
    check_output_path("--out", out_dir, "dir")
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only: no display needed
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("plot", "matplotlib", "matplotlib installed: python3 -m pip install '.[plot]'") from None
    with reading(h5_path, "RUN.h5"):
        run = _read(h5_path, meta)
    if run["frames"] is None and run["flow"] is None:
        raise InputError("RUN.h5", h5_path, "a run with /fields/cell or /fields/flow_field to plot")
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    if run["frames"] is not None:
        paths += _cell_figures(plt, run, out_dir)
    if run["flow"] is not None:
        paths.append(_flow_figure(plt, run, os.path.join(out_dir, "flow_midplane.png")))
    return paths


def _read(h5_path: str, meta: dict) -> dict:
    with h5py.File(h5_path, "r") as f:
        # the config entries the figures use are looked up here, where a missing one is the file's fault
        run = {"lattice": _lattice(meta["config"]), "box_um": meta["config"]["geometry"]["box_um"],
               "dt_s": meta["derived"]["dt_s"],
               "analysis": dict(f["analysis"].attrs) if "analysis" in f else {}, "frames": None, "flow": None}
        if "fields/cell" in f and "static/cell" in f:
            static, cell = f["static/cell"], f["fields/cell"]
            frames, steps = cell["vertices_um"][()], cell["step"][()]
            if "initial_vertices_um" in static:  # step 0
                frames = np.concatenate([static["initial_vertices_um"][()][None], frames])
                steps = np.concatenate([[0], steps])
            run.update(frames=frames.astype(np.float64), frame_steps=steps, triangles=static["triangles"][()])
        if "fields/flow_field" in f and len(f["fields/flow_field/step"]):
            run["flow"] = f["fields/flow_field/velocity_um_s"][()].astype(np.float64).mean(axis=0)
    return run


def _lattice(config):
    """(λ, Δλ, R, (x_p, y_p)) of a dld run, None otherwise."""
    g = config["geometry"]
    if g["kind"] != "dld":
        return None
    lx, ly = g["box_um"][:2]
    return g["spacing_um"], g["row_shift_um"], 0.5 * g["post_diameter_um"], (0.5 * lx, 0.5 * ly)


def _cell_figures(plt, run, out_dir) -> list[str]:
    from matplotlib.patches import Circle, Rectangle

    from .analysis.dld_cell import PAPER_REST_SEMI_AXES_UM, cell_dynamics, post_distances

    # a/a0 and W_eff = bc/(b0 c0) against the paper's rest semi-axes, as the run's summary
    dyn = cell_dynamics(run["frames"], run["triangles"], rest_semi_axes=PAPER_REST_SEMI_AXES_UM)
    t_ms = run["frame_steps"] * run["dt_s"] * 1e3
    lattice = run["lattice"]
    c = dyn.centroid
    analysis = run["analysis"]

    fig, ax = plt.subplots(figsize=(7, 5))
    if lattice is not None:
        lam, shift, radius, (xp, yp) = lattice
        beta = analysis.get("beta_um")
        x0, x1 = c[:, 0].min() - lam, c[:, 0].max() + lam
        y0, y1 = c[:, 1].min() - lam, c[:, 1].max() + lam
        for k in range(int(np.floor((x0 - xp) / lam)), int(np.ceil((x1 - xp) / lam)) + 1):
            for m in range(int(np.floor((y0 - yp - k * shift) / lam)) - 1, int(np.ceil((y1 - yp - k * shift) / lam)) + 2):
                cx, cy = xp + k * lam, yp + k * shift + m * lam
                ax.add_patch(Circle((cx, cy), radius, color="0.75", zorder=1))
                if beta is not None:  # the first stream along the post top
                    ax.add_patch(Rectangle((cx - 0.5 * radius, cy + radius), radius, beta, color="tab:orange",
                                           alpha=0.35, lw=0, zorder=1))
        k0 = np.rint((c[0, 0] - xp) / lam)
        m0 = np.rint((c[0, 1] - yp - k0 * shift) / lam)
        xs = np.array([x0, x1])
        top = yp + k0 * shift + m0 * lam + radius
        ax.plot(xs, top + (xs - (xp + k0 * lam)) * shift / lam, "--", color="0.4", lw=0.8,
                label="array direction (DP path)")
        if beta is not None:
            ax.plot([], [], "s", color="tab:orange", alpha=0.35, label=f"first stream, β = {beta:.2f} µm")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    ax.plot(c[:, 0], c[:, 1], "-", color="tab:red", lw=1.5, zorder=3, label="cell centroid")
    ax.plot(c[0, 0], c[0, 1], "o", color="tab:red", zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [µm] (flow)")
    ax.set_ylabel("y [µm]")
    mode = analysis.get("cell_mode")
    title = "cell path" + (f": {mode}, I_d = {analysis['cell_I_d']:.2f}" if mode and "cell_I_d" in analysis else "")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    path_png = os.path.join(out_dir, "cell_path.png")
    fig.savefig(path_png, dpi=120, bbox_inches="tight")
    plt.close(fig)

    passages = np.zeros((0, 2), int)
    if lattice is not None:
        lam, shift, radius, centre = lattice
        passages = post_distances(run["frames"], centre, radius, lam, shift, centroids_um=c).passages
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for ax, y, label in zip(axes, (dyn.theta_deg, dyn.theta_d_deg, dyn.a_ratio, dyn.w_eff),
                            ("θ [°]", "θ_D [°]", "a/a0", "W_eff = bc/(b0 c0)")):
        ax.plot(t_ms, y, "-", color="tab:blue", lw=1.2)
        for s, e in passages:
            ax.axvspan(t_ms[s], t_ms[e - 1], color="0.85", lw=0)
        ax.set_ylabel(label)
    axes[0].set_title("cell shape and orientation" + ("; shaded: passages along a post top" if len(passages) else ""))
    axes[-1].set_xlabel("t [ms]")
    dyn_png = os.path.join(out_dir, "cell_dynamics.png")
    fig.savefig(dyn_png, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return [path_png, dyn_png]


def _flow_figure(plt, run, path) -> str:
    from matplotlib.patches import Circle

    u = run["flow"]  # [nx, ny, nz, 3], µm/s
    lx, ly, _ = run["box_um"]
    nz = u.shape[2]
    mid = u[:, :, (nz - 1) // 2:nz // 2 + 1].mean(axis=2)  # the bin layer(s) at mid-height
    speed = np.linalg.norm(mid, axis=-1)
    fig, ax = plt.subplots(figsize=(6, 5))
    im = ax.imshow(speed.T, origin="lower", extent=(0, lx, 0, ly), cmap="viridis")
    nx, ny = speed.shape
    xs, ys = (np.arange(nx) + 0.5) * lx / nx, (np.arange(ny) + 0.5) * ly / ny
    every = max(1, max(nx, ny) // 20)
    X, Y = np.meshgrid(xs[::every], ys[::every], indexing="ij")
    ax.quiver(X, Y, mid[::every, ::every, 0], mid[::every, ::every, 1], color="white", width=0.003)
    lattice = run["lattice"]
    if lattice is not None:
        ax.add_patch(Circle(lattice[3], lattice[2], fill=False, color="white", lw=1.0))
    fig.colorbar(im, ax=ax, label="|u| [µm/s]")
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_title("flow field at mid-height, averaged over the reports")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
