"""A design query beyond the paper: which row shifts separate two cells, from a collected sweep.

At one flow rate a cell is displaced (DP) below its critical shift Δλ_c(Ca) and zig-zags (ZZ) above it
(the paper, section III.A). Two cells of capillary numbers Ca_A and Ca_B (or shear moduli µ_A, µ_B at
the sweep's shear rate: Ca = γ̇ η D_r/µ, so Ca·µ is the sweep's one constant) are therefore separated —
one DP, the other ZZ — for Δλ between their two critical shifts.

The grid knows Δλ_c only as a bracket per grid Ca (``warpdld.sweep.results.critical_shifts``: above the
largest DP shift, below the smallest ZZ shift). Between grid Ca values both bracket ends are
interpolated linearly in log Ca; outside the grid's Ca range the nearest grid Ca's bracket is used and
the answer is marked as an extrapolation. With brackets (lo_A, hi_A) below (lo_B, hi_B):

- ``certain``: [hi_A, lo_B], where the grid shows A zig-zagging and B displaced (empty if hi_A > lo_B:
  the brackets overlap and the grid does not separate the cells);
- ``possible``: (lo_A, hi_B), outside which the grid rules a separation out.
"""
from __future__ import annotations

import math

from .errors import InputError
from .sweep.results import CriticalShift, critical_shifts


def _bracket_at(brackets: list[CriticalShift], ca: float) -> dict:
    """Δλ_c bracket at ``ca`` from the grid's brackets: exact, interpolated in log Ca, or extrapolated."""
    cas = [b.ca for b in brackets]
    for b in brackets:
        if math.isclose(b.ca, ca, rel_tol=1e-9):
            return {"lo": b.lo, "hi": b.hi, "basis": "grid", "grid_ca": [b.ca]}
    if ca < cas[0] or ca > cas[-1]:
        b = brackets[0] if ca < cas[0] else brackets[-1]
        return {"lo": b.lo, "hi": b.hi, "basis": "extrapolated", "grid_ca": [b.ca]}
    k = next(i for i, c in enumerate(cas) if c > ca)
    a, b = brackets[k - 1], brackets[k]
    t = (math.log(ca) - math.log(a.ca)) / (math.log(b.ca) - math.log(a.ca))

    def lerp(x, y):
        return None if x is None or y is None else x + t * (y - x)

    return {"lo": lerp(a.lo, b.lo), "hi": lerp(a.hi, b.hi), "basis": "interpolated", "grid_ca": [a.ca, b.ca]}


def _check_positive(key: str, values, what: str) -> None:
    """Inputs > 0 and finite: Ca enters through its log, and an answer at Ca = inf or 0 is no answer."""
    for v in values:
        if not (math.isfinite(v) and v > 0):
            raise InputError(key, v, what)


def design_query(rows: list[dict], ca=None, shear_moduli_uN_m=None, contrast: float | None = None,
                 source: str | None = None) -> dict:
    """The row-shift range that displaces one cell and zig-zags the other (see the module docstring).

    Args:
        rows: a collected sweep (``warpdld.sweep.read_collected``).
        ca: (Ca_A, Ca_B), or None with ``shear_moduli_uN_m`` = (µ_A, µ_B) [µN/m].
        contrast: the viscosity ratio C to use, needed when the sweep has several.
        source: the workspace or CSV the rows are from (named in errors).

    Raises:
        InputError: a Ca or modulus not finite and > 0 (or a modulus whose Ca is not), no point with a
            mode, a point with Ca <= 0, several C without ``contrast``, or moduli on a sweep whose points
            do not share one flow rate.
    """
    _check_positive("--ca", ca or (), "a finite capillary number > 0")
    _check_positive("--shear-modulus", shear_moduli_uN_m or (), "a finite shear modulus > 0 [µN/m]")
    contrasts = sorted({r["C"] for r in rows if r.get("mode") in ("DP", "IM", "ZZ")})
    if not contrasts:
        raise InputError("DIR", source, "a collected sweep with at least one point with a mode (DP, IM, ZZ)")
    for r in rows:
        if r.get("mode") in ("DP", "IM", "ZZ") and r["Ca"] is not None and not r["Ca"] > 0:
            raise InputError("DIR", source, f"a sweep whose points have Ca > 0 (point {r.get('point')} has {r['Ca']})")
    if contrast is None and len(contrasts) > 1:
        raise InputError("--viscosity-ratio", None, "one of " + ", ".join(f"{c:g}" for c in contrasts))
    c = contrasts[0] if contrast is None else contrast
    if c not in contrasts:
        raise InputError("--viscosity-ratio", contrast, "one of " + ", ".join(f"{c:g}" for c in contrasts))
    rows = [r for r in rows if r["C"] == c and r.get("mode") in ("DP", "IM", "ZZ")]
    rates = [r["shear_rate_per_s"] for r in rows if r.get("shear_rate_per_s")]
    notes = []
    if shear_moduli_uN_m is not None:
        k = [r["Ca"] * r["shear_modulus_uN_m"] for r in rows if r.get("shear_modulus_uN_m") and r.get("Ca")]
        if not k:
            raise InputError("--shear-modulus", list(shear_moduli_uN_m), "--ca (the sweep stored no shear moduli)")
        spread = (max(k) - min(k)) / max(k)
        if spread > 0.02:
            raise InputError("--shear-modulus", list(shear_moduli_uN_m), f"--ca: the sweep's points differ in "
                             f"γ̇ηD_r = Ca·µ by {100 * spread:.0f} % (not one flow rate)")
        k_mean = sum(k) / len(k)
        ca = [k_mean / mu for mu in shear_moduli_uN_m]
        for mu, value in zip(shear_moduli_uN_m, ca):  # a modulus near 0 or huge overflows or underflows Ca
            if not (math.isfinite(value) and value > 0):
                raise InputError("--shear-modulus", mu, f"a modulus that gives a finite Ca > 0 (Ca·µ = "
                                 f"{k_mean:.4g} µN/m gives Ca = {value:g})")
    brackets = critical_shifts(rows)
    cells = []
    for label, value, mu in zip("AB", ca, shear_moduli_uN_m or (None, None)):
        cells.append({"label": label, "Ca": value, "shear_modulus_uN_m": mu, **_bracket_at(brackets, value)})
        if cells[-1]["basis"] == "extrapolated":
            notes.append(f"cell {label}: Ca = {value:.4g} lies outside the grid's Ca range "
                         f"[{brackets[0].ca:g}, {brackets[-1].ca:g}]: extrapolated (nearest grid Ca's bracket)")
    a, b = cells

    def mid(x):
        ends = [e for e in (x["lo"], x["hi"]) if e is not None]
        return sum(ends) / len(ends) if ends else math.nan

    if b["lo"] is not None and a["hi"] is not None and a["hi"] <= b["lo"]:
        low, high = a, b
    elif a["lo"] is not None and b["hi"] is not None and b["hi"] <= a["lo"]:
        low, high = b, a
    else:
        low, high = (a, b) if mid(a) <= mid(b) else (b, a)
    for x in cells:
        if x["lo"] is not None and x["hi"] is not None and x["lo"] > x["hi"]:
            notes.append(f"cell {x['label']}: the grid has a DP point above a ZZ point near Ca = {x['Ca']:.4g} "
                         "(bracket inverted): refine or repeat with other seeds")
        elif x["lo"] is None and x["hi"] is None:
            notes.append(f"cell {x['label']}: only IM points near its Ca: the grid does not bracket Δλ_c there")
        elif x["hi"] is None:
            notes.append(f"cell {x['label']}: no ZZ point at its Ca: Δλ_c above {_um(x['lo'])} µm only (add larger shifts)")
        elif x["lo"] is None:
            notes.append(f"cell {x['label']}: no DP point at its Ca: Δλ_c below {_um(x['hi'])} µm only (add smaller shifts)")
    certain = None
    if low["hi"] is not None and high["lo"] is not None and low["hi"] <= high["lo"]:
        certain = [low["hi"], high["lo"]]
    possible = [low["lo"] if low["lo"] is not None else 0.0, high["hi"]]
    separates = certain is not None
    if not separates:
        notes.append("the ranges do not separate at this grid's resolution: the two Δλ_c brackets overlap "
                     f"or are open (refine the grid in Δλ between {_um(possible[0])} and {_um(possible[1])} µm near these Ca)")
    return {"C": c, "shear_rate_per_s": sum(rates) / len(rates) if rates else None, "cells": cells,
            "displaced": high["label"], "zigzags": low["label"], "separates": separates,
            "certain_um": certain, "possible_um": possible, "notes": notes}


def _um(x) -> str:
    return "?" if x is None else f"{x:.3g}"


def format_answer(answer: dict) -> str:
    """The design answer as text lines."""
    um = _um
    rate = answer["shear_rate_per_s"]
    lines = [f"sweep at C = {answer['C']:g}" + (f", shear rate u_max/G = {rate:.4g} 1/s" if rate else "")]
    for x in answer["cells"]:
        mu = f", µ = {x['shear_modulus_uN_m']:.4g} µN/m" if x["shear_modulus_uN_m"] else ""
        where = {"grid": "grid Ca", "interpolated": "interpolated in log Ca between {} and {}",
                 "extrapolated": "EXTRAPOLATED from grid Ca {}"}[x["basis"]].format(*x["grid_ca"], "")
        lines.append(f"cell {x['label']}: Ca = {x['Ca']:.4g}{mu}: Δλ_c in ({um(x['lo'])}, {um(x['hi'])}) µm ({where})")
    hi_, lo_ = answer["displaced"], answer["zigzags"]
    if answer["separates"]:
        c0, c1 = answer["certain_um"]
        lines.append(f"cell {hi_} DP and cell {lo_} ZZ for Δλ in [{um(c0)}, {um(c1)}] µm (certain at the grid's "
                     f"resolution); possibly in ({um(answer['possible_um'][0])}, {um(answer['possible_um'][1])}) µm")
    else:
        lines.append(f"no row shift separates them at this grid's resolution; a separation is possible only in "
                     f"({um(answer['possible_um'][0])}, {um(answer['possible_um'][1])}) µm "
                     f"(cell {hi_} DP, cell {lo_} ZZ)")
    lines += [f"note: {n}" for n in answer["notes"]]
    return "\n".join(lines)
