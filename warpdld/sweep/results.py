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
import math
import os
import re
import tomllib

from . import workspace as ws
from ..errors import InputError

#: Columns of ``warpdld sweep collect``, in order (units in the names; Ca, C, I_d dimensionless).
COLUMNS = ("point", "state", "Ca", "dlambda_um", "C", "seed", "I_d", "mode", "u_rbc_over_u_ave", "rows",
           "d_far_um", "d_close_um", "wall_s", "Ca_run", "shear_rate_per_s", "shear_modulus_uN_m")
COLLECTED_CSV = "sweep.csv"
_NUMBER_COLUMNS = set(COLUMNS) - {"point", "state", "mode"}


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


#: COLUMNS read from the point's resolved scene.toml, and where in it.
_SCENE_COLUMNS = {"Ca": ("flow", "capillary_number"), "dlambda_um": ("geometry", "row_shift_um"),
                  "C": ("cells", "viscosity_ratio"), "seed": ("run", "seed")}
#: COLUMNS read from the done marker that are numbers.
_DONE_NUMBERS = ("I_d", "u_rbc_over_u_ave", "rows", "d_far_um", "d_close_um", "wall_s", "Ca_run",
                 "shear_rate_per_s", "shear_modulus_uN_m")
#: The state of a point in the status table whose files cannot be read (``point_row`` raised).
CORRUPT = "corrupt"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _scene_values(point_dir: str) -> dict:
    """The _SCENE_COLUMNS of the point's resolved scene (InputError naming the file if it is damaged)."""
    path = os.path.join(point_dir, ws.SCENE_FILE)
    try:
        with open(path, "rb") as fh:
            scene = tomllib.load(fh)
    except OSError as e:
        raise InputError("DIR", path, f"a readable resolved scene ({e.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise InputError("DIR", path, f"a resolved scene as `warpdld sweep run` writes it (UTF-8 TOML: {e})"
                         ) from None
    values = {}
    for column, (section, key) in _SCENE_COLUMNS.items():
        table = scene.get(section)
        values[column] = table.get(key) if isinstance(table, dict) else None
        if not _is_number(values[column]):
            raise InputError("DIR", path, f"a resolved scene with a number [{section}] {key} (it has "
                             f"{'none' if values[column] is None else repr(values[column])})")
    return values


def point_row(point_dir: str) -> dict:
    """The point's row: COLUMNS plus ``progress`` (last reported step), ``error`` (failed points) and
    ``so_far`` (a point not done: its last report, ``workspace.last_report``).

    Raises:
        InputError: the point's scene.toml or a marker is damaged (the error names the file).
    """
    scene = _scene_values(point_dir)
    state = ws.point_state(point_dir)
    done_path = os.path.join(point_dir, ws.DONE_FILE)
    done = ws.read_json(done_path) if state == "done" else None
    summary = (done or {}).get("summary", {})
    a = summary.get("analysis", {}) if isinstance(summary, dict) else None
    derived = summary.get("derived", {}) if isinstance(summary, dict) else None
    if not isinstance(a, dict) or not isinstance(derived, dict):
        raise InputError("DIR", done_path, 'a done marker with "summary": {"analysis": {...}, "derived": {...}}')
    ca_run = _pick(derived, "Ca_realised", "Ca_realized", "Ca")
    failed = ws.read_json(os.path.join(point_dir, ws.FAILED_FILE)) if state == "failed" else None
    # running or interrupted: the last report's rows, I_d and mode so far (the status table's; not
    # results, so not in COLUMNS, the CSV, Fig. 2 or the design query)
    so_far = ws.last_report(point_dir) if done is None else {}
    row = {
        "point": os.path.basename(point_dir), "state": state, "so_far": so_far, **scene,
        "Ca": scene["Ca"] if scene["Ca"] > 0 else ca_run,
        "I_d": _pick(a, "I_d", "cell_I_d"), "mode": _pick(a, "mode", "cell_mode"),
        "u_rbc_over_u_ave": _u_ratio(a), "rows": _pick(a, "rows", "cell_rows"),
        "d_far_um": _pick(a, "d_far_um", "cell_d_far_mean_um"),
        "d_close_um": _pick(a, "d_close_um", "cell_d_close_mean_um"),
        "wall_s": (done or {}).get("wall_s") or (ws.attempts_wall_s(point_dir) or None),
        "Ca_run": ca_run, "shear_rate_per_s": derived.get("shear_rate_per_s"),
        "shear_modulus_uN_m": derived.get("shear_modulus_uN_m"),
        "progress": ws.last_step(point_dir), "error": (failed or {}).get("error"),
    }
    # the results must be numbers (a mode a string): the CSV, the design query and the figures compute with them
    for c in ("mode", *_DONE_NUMBERS):
        if row[c] is not None and not (isinstance(row[c], str) if c == "mode" else _is_number(row[c])):
            raise InputError("DIR", done_path, f"a done marker whose {c} is "
                             f"{'a string' if c == 'mode' else 'a finite number'} (it is {row[c]!r})")
    return row


def status_table(workspace: str) -> str:
    """``warpdld sweep status``: one line per point and a count per state; a point not done shows
    its rows, I_d and mode so far, marked ``~``; a point whose files are damaged is CORRUPT, with why."""
    rows = []
    for d in ws.point_dirs(workspace):
        try:
            rows.append(point_row(d))
        except InputError as e:  # one damaged point must not hide the state of the others
            rows.append({**dict.fromkeys(COLUMNS), "point": os.path.basename(d), "state": CORRUPT,
                         "so_far": {}, "progress": "", "error": str(e)})
    head = ("point", "state", "step", "rows", "I_d", "mode", "u/U", "wall_s", "error")
    table = [head]
    for r in rows:
        s = r["so_far"]
        rows_, i_d, mode = (r["rows"], r["I_d"], r["mode"]) if not s else (s.get("rows"), s.get("I_d"), s.get("mode"))
        mark = "~" if s else ""
        error = str(r["error"] or "")
        table.append((r["point"], r["state"], r["progress"] or "-", mark + _fmt(rows_, ".2f"),
                      mark + _fmt(i_d, ".3f"), mark + (mode or "-"), _fmt(r["u_rbc_over_u_ave"], ".3f"),
                      _fmt(r["wall_s"], ".0f"), error if r["state"] == CORRUPT else error[:80]))
    widths = [max(len(str(row[k])) for row in table) for k in range(len(head))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip() for row in table]
    counts = {s: sum(r["state"] == s for r in rows) for s in (*ws.STATES, CORRUPT)}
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
    """Rows of a collected CSV with its numbers parsed (empty cells None); a workspace means its sweep.csv.

    Raises:
        InputError: not a collected sweep CSV (the error names the line and column of a bad cell).
    """
    if os.path.isdir(path):
        path = os.path.join(path, COLLECTED_CSV)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames is None or not {"Ca", "dlambda_um", "mode"} <= set(reader.fieldnames):
                raise InputError("DIR", path, "a CSV written by `warpdld sweep collect`")
            return [_collected_row(path, reader.line_num, r) for r in reader]
    except OSError:
        raise InputError("DIR", path, "a sweep workspace after `warpdld sweep collect`, or its CSV") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError("DIR", path, f"a UTF-8 CSV written by `warpdld sweep collect` ({e})") from None


def _collected_row(path: str, line: int, raw: dict) -> dict:
    def bad(why):
        return InputError("DIR", path, f"a CSV written by `warpdld sweep collect` (line {line}: {why})")

    if None in raw or None in raw.values():  # csv.DictReader's marks of more or fewer cells than the header
        raise bad("not as many cells as the header has columns")
    row = {}
    for k, v in raw.items():
        if v == "" or k not in _NUMBER_COLUMNS:
            row[k] = v or None
        else:
            row[k] = _finite(v)
            if row[k] is None:
                raise bad(f"column {k} is {v!r}, not a finite number")
    if row.get("mode") is not None and (row.get("dlambda_um") is None or row.get("C") is None):
        raise bad("a point with a mode needs its dlambda_um and C")
    return row


def _finite(text: str) -> float | None:
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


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
