"""A sweep's results: one row per point (status table, collected CSV) and the critical shift Δλ_c(Ca).

A point's row comes from its resolved scene (Ca, Δλ, C, seed) and its done marker, whose summary holds
the run's ``/analysis`` attributes (the cell's ``cell_*`` keys, ``warpdld.analysis.dld_cell``, and the
run's verdict) and its derived numbers; a quantity the run did not store stays empty.

The critical shift follows the paper (section III.A): "the transition between DP and ZZ modes, which
can be characterized by a small range of Δλ values for every fixed Ca". From a grid it is bracketed per
Ca: Δλ_c lies above the largest shift with a DP point and below the smallest shift with a ZZ point
(IM points lie in between). One side is missing where a Ca has no DP or no ZZ point; the bracket is
inverted (``overlap``) where a DP point lies above a ZZ point (seeds that disagree, or the fluctuating
I_d at low Ca the paper notes).
"""
from __future__ import annotations

import csv
import dataclasses
import os
import re
import tomllib

from . import workspace as ws
from ..errors import InputError

#: Columns of ``warpdld sweep collect``, in order (units in the names; Ca, C, I_d dimensionless).
COLUMNS = ("point", "state", "Ca", "dlambda_um", "C", "seed", "I_d", "mode", "u_rbc_over_u_ave", "rows",
           "d_far_um", "d_close_um", "wall_s", "Ca_run", "shear_rate_per_s", "shear_modulus_uN_m")
COLLECTED_CSV = "sweep.csv"


def _pick(d: dict, *names):
    for n in names:
        if d.get(n) is not None:
            return d[n]
    return None


def _u_ratio(analysis: dict):
    """u_RBC/U_ave under whatever name the run stored it (e.g. ``cell_u_rbc_over_u_ave``)."""
    for k, v in sorted(analysis.items()):
        if v is not None and re.search(r"u_rbc.*u_ave", k, re.IGNORECASE):
            return v
    return None


def point_row(point_dir: str) -> dict:
    """The point's row: COLUMNS plus ``progress`` (last reported step), ``error`` (failed points) and
    ``so_far`` (a point not done: its last report, ``workspace.last_report``)."""
    with open(os.path.join(point_dir, ws.SCENE_FILE), "rb") as fh:
        scene = tomllib.load(fh)
    state = ws.point_state(point_dir)
    done = ws.read_json(os.path.join(point_dir, ws.DONE_FILE)) if state == "done" else None
    summary = (done or {}).get("summary", {})
    a, derived = summary.get("analysis", {}), summary.get("derived", {})
    requested = scene["flow"]["capillary_number"]
    ca_run = _pick(derived, "Ca_realised", "Ca_realized", "Ca")
    failed = ws.read_json(os.path.join(point_dir, ws.FAILED_FILE)) if state == "failed" else None
    # running or interrupted: the last report's rows, I_d and mode so far (the status table's; not
    # results, so not in COLUMNS, the CSV, Fig. 2 or the design query)
    so_far = ws.last_report(point_dir) if done is None else {}
    return {
        "point": os.path.basename(point_dir), "state": state, "so_far": so_far,
        "Ca": requested if requested > 0 else ca_run,
        "dlambda_um": scene["geometry"]["row_shift_um"], "C": scene["cells"]["viscosity_ratio"],
        "seed": scene["run"]["seed"],
        "I_d": _pick(a, "I_d", "cell_I_d"), "mode": _pick(a, "mode", "cell_mode"),
        "u_rbc_over_u_ave": _u_ratio(a), "rows": _pick(a, "rows", "cell_rows"),
        "d_far_um": _pick(a, "d_far_um", "cell_d_far_mean_um"),
        "d_close_um": _pick(a, "d_close_um", "cell_d_close_mean_um"),
        "wall_s": (done or {}).get("wall_s") or (ws.attempts_wall_s(point_dir) or None),
        "Ca_run": ca_run, "shear_rate_per_s": derived.get("shear_rate_per_s"),
        "shear_modulus_uN_m": derived.get("shear_modulus_uN_m"),
        "progress": ws.last_step(point_dir), "error": (failed or {}).get("error"),
    }


def status_table(workspace: str) -> str:
    """``warpdld sweep status``: one line per point and a count per state; a point not done shows
    its rows, I_d and mode so far, marked ``~``."""
    rows = [point_row(d) for d in ws.point_dirs(workspace)]
    head = ("point", "state", "step", "rows", "I_d", "mode", "u/U", "wall_s", "error")
    table = [head]
    for r in rows:
        s = r["so_far"]
        rows_, i_d, mode = (r["rows"], r["I_d"], r["mode"]) if not s else (s.get("rows"), s.get("I_d"), s.get("mode"))
        mark = "~" if s else ""
        table.append((r["point"], r["state"], r["progress"] or "-", mark + _fmt(rows_, ".2f"),
                      mark + _fmt(i_d, ".3f"), mark + (mode or "-"), _fmt(r["u_rbc_over_u_ave"], ".3f"),
                      _fmt(r["wall_s"], ".0f"), (r["error"] or "")[:80]))
    widths = [max(len(str(row[k])) for row in table) for k in range(len(head))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip() for row in table]
    counts = {s: sum(r["state"] == s for r in rows) for s in ws.STATES}
    lines.append(", ".join(f"{n} {s}" for s, n in counts.items() if n) + f" of {len(rows)} points")
    return "\n".join(lines)


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def collect(workspace: str, out: str | None = None) -> str:
    """Write the CSV of every point (COLUMNS; empty cells for what a point lacks); returns its path."""
    rows = [point_row(d) for d in ws.point_dirs(workspace)]
    path = out or os.path.join(workspace, COLLECTED_CSV)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(["" if r[c] is None else repr(r[c]) if isinstance(r[c], float) else r[c] for c in COLUMNS])
    os.replace(tmp, path)
    return path


def read_collected(path: str) -> list[dict]:
    """Rows of a collected CSV with numbers parsed (empty cells None); a workspace means its sweep.csv.

    Raises:
        InputError: not a collected sweep CSV.
    """
    if os.path.isdir(path):
        path = os.path.join(path, COLLECTED_CSV)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames is None or not {"Ca", "dlambda_um", "mode"} <= set(reader.fieldnames):
                raise InputError("DIR", path, "a CSV written by `warpdld sweep collect`")
            raw = list(reader)
    except OSError:
        raise InputError("DIR", path, "a sweep workspace after `warpdld sweep collect`, or its CSV") from None
    text = ("point", "state", "mode")
    return [{k: None if v == "" else v if k in text else float(v) for k, v in r.items()} for r in raw]


def sweep_rows(source: str) -> list[dict]:
    """Rows of a workspace (read from its points, collected or not) or of a collected CSV."""
    if os.path.isdir(os.path.join(source, ws.POINTS_DIR)):
        return [point_row(d) for d in ws.point_dirs(source)]
    return read_collected(source)


@dataclasses.dataclass(frozen=True)
class CriticalShift:
    """Δλ_c at one Ca from the grid: above ``lo`` (largest DP shift) and below ``hi`` (smallest ZZ shift)
    [µm]; None where the grid has no DP (no lower bound) or no ZZ point (no upper bound)."""

    ca: float
    lo: float | None
    hi: float | None

    @property
    def overlap(self) -> bool:
        """A DP point above a ZZ point: the grid does not separate the modes at this Ca."""
        return self.lo is not None and self.hi is not None and self.lo > self.hi

    @property
    def estimate(self) -> float | None:
        """Middle of the bracket (the plotted Δλ_c line), where both sides exist."""
        return None if self.lo is None or self.hi is None else 0.5 * (self.lo + self.hi)


def critical_shifts(rows: list[dict]) -> list[CriticalShift]:
    """Δλ_c bracket per Ca (ascending) from rows with ``Ca``, ``dlambda_um`` and ``mode``."""
    by_ca: dict[float, list[dict]] = {}
    for r in rows:
        if r.get("mode") in ("DP", "IM", "ZZ") and r.get("Ca") is not None:
            by_ca.setdefault(float(r["Ca"]), []).append(r)
    out = []
    for ca in sorted(by_ca):
        dp = [r["dlambda_um"] for r in by_ca[ca] if r["mode"] == "DP"]
        zz = [r["dlambda_um"] for r in by_ca[ca] if r["mode"] == "ZZ"]
        out.append(CriticalShift(ca, max(dp) if dp else None, min(zz) if zz else None))
    return out
