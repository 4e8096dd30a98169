"""The paper's Fig. 2 (mode diagram) and Fig. 3 (u_RBC/U_ave colour map) from a sweep.

Paper, Fig. 2: "Different modes, including displacement (DP, solid triangles), intermediate (IM, *
symbols), and zigzagging (ZZ, hollow triangles) modes, are shown. [...] The DP-ZZ transition or a
corresponding critical shift Δλ_c is indicated schematically by the red dashed line." Fig. 3: "Color map
of RBC velocity u_RBC normalized by the average flow velocity U_ave as a function of Ca and Δλ. The black
circles mark the conditions for which the ratio u_RBC/U_ave is smaller than unity." Here the red dashed
line joins the middles of the grid's Δλ_c brackets (``warpdld.sweep.results.critical_shifts``) and the
red bars show the brackets themselves. One panel per viscosity contrast C in the sweep.
"""
from __future__ import annotations

import os

from ..errors import InputError
from ..io.paths import check_output_path
from .results import critical_shifts, sweep_rows

FIG2, FIG3 = "fig2_modes.png", "fig3_velocity.png"


def _critical_line(ax, rows) -> None:
    brackets = critical_shifts(rows)
    line = [(b.ca, b.estimate) for b in brackets if b.estimate is not None]
    if line:
        ax.plot(*zip(*line), "r--", lw=1.5, label="Δλ_c (bracket middle)")
    labelled = False
    for b in brackets:  # under the points (zorder 1)
        if b.lo is not None and b.hi is not None:
            ax.plot([b.ca, b.ca], [b.lo, b.hi], "r-", lw=6, alpha=0.2, zorder=1,
                    label=None if labelled else "Δλ_c bracket")
            labelled = True
        elif b.lo is not None:
            ax.plot(b.ca, b.lo, "r^", ms=4, alpha=0.6, zorder=1)  # Δλ_c above the largest shift: no ZZ point
        elif b.hi is not None:
            ax.plot(b.ca, b.hi, "rv", ms=4, alpha=0.6, zorder=1)  # Δλ_c below the smallest shift: no DP point


def _axes(ax, title: str, rows) -> None:
    """Log Ca axis labelled at the grid's Ca values."""
    from matplotlib.ticker import NullFormatter

    cas = sorted({r["Ca"] for r in rows})
    ax.set(xscale="log", xlabel="Ca", ylabel="Δλ [µm]", title=title)
    ax.set_xticks(cas, [f"{c:g}" for c in cas])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.margins(x=0.15, y=0.1)


def plot_modes(source: str, out: str | None = None) -> list[str]:
    """Draw Fig. 2 and Fig. 3 of a sweep workspace (or a collected CSV) into ``out`` (default: the
    workspace, or the CSV's directory); returns the two PNG paths.

    Raises:
        InputError: ``out`` not writable, no matplotlib, or no point with Ca and Δλ to draw.
    """
    if out is None:  # an empty --out is refused, not taken for the default
        out = source if os.path.isdir(source) else os.path.dirname(os.path.abspath(source))
    check_output_path("--out", out, "dir")
    try:
        import matplotlib
    except ImportError:
        raise InputError("plot", source, "matplotlib installed: python3 -m pip install '.[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    rows = [r for r in sweep_rows(source) if r["Ca"] and r["dlambda_um"] is not None]
    if not rows:
        raise InputError("DIR", source, "a sweep with points of Ca > 0 (flow.capillary_number or a run's Ca)")
    os.makedirs(out, exist_ok=True)
    contrasts = sorted({r["C"] for r in rows})
    paths = []

    fig, axes = plt.subplots(1, len(contrasts), figsize=(6.6 * len(contrasts), 4.2), squeeze=False)
    for ax, c in zip(axes[0], contrasts):
        sub = [r for r in rows if r["C"] == c]
        styles = {"DP": dict(marker="^", edgecolors="k", facecolors="k", label="DP"),
                  "IM": dict(marker="*", color="k", label="IM"),
                  "ZZ": dict(marker="^", edgecolors="k", facecolors="white", label="ZZ"),
                  None: dict(marker="x", color="0.6", label="no verdict")}
        for mode, style in styles.items():
            pts = [(r["Ca"], r["dlambda_um"]) for r in sub if (r["mode"] if r["mode"] in styles else None) == mode]
            if pts:
                ax.scatter(*zip(*pts), s=60, zorder=3, **style)
        _critical_line(ax, sub)
        _axes(ax, f"mode diagram, C = {c:g}", sub)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    paths.append(os.path.join(out, FIG2))
    fig.savefig(paths[-1], dpi=150)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(contrasts), figsize=(5.8 * len(contrasts), 4.2), squeeze=False)
    for ax, c in zip(axes[0], contrasts):
        sub = [r for r in rows if r["C"] == c]
        known = [r for r in sub if r["u_rbc_over_u_ave"] is not None]
        if known:
            v = [r["u_rbc_over_u_ave"] for r in known]
            norm = (mcolors.TwoSlopeNorm(1.0, min(v), max(v)) if min(v) < 1.0 < max(v)
                    else mcolors.Normalize(min(v), max(v) if max(v) > min(v) else min(v) + 1e-9))
            sc = ax.scatter([r["Ca"] for r in known], [r["dlambda_um"] for r in known], c=v, cmap="coolwarm",
                            norm=norm, marker="s", s=260, zorder=2)
            fig.colorbar(sc, ax=ax, label="u_RBC / U_ave")
            slow = [(r["Ca"], r["dlambda_um"]) for r in known if r["u_rbc_over_u_ave"] < 1.0]
            if slow:
                ax.scatter(*zip(*slow), s=420, facecolors="none", edgecolors="k", linewidths=1.5, zorder=3)
        else:
            ax.text(0.5, 0.5, "no point stored u_RBC/U_ave", ha="center", transform=ax.transAxes)
        _critical_line(ax, sub)
        _axes(ax, f"u_RBC/U_ave, C = {c:g} (circled: < 1)", sub)
    fig.tight_layout()
    paths.append(os.path.join(out, FIG3))
    fig.savefig(paths[-1], dpi=150)
    plt.close(fig)
    return paths
