"""SWEEP.toml: a base scene plus override lists, validated strictly and expanded to a grid of points.

Format (every table but ``[grid]`` optional)::

    [sweep]
    scene = "dld_rbc.toml"          # a scene file (relative to this file) or a builtin scene name
    name = "paper_first_grid"       # default: the file name without .toml

    [set]                           # one value per key, applied to every point
    run.checkpoint_interval = 20000

    [grid]                          # one list per key; the points are the product of the lists
    flow.capillary_number = [0.005, 0.05, 0.4]
    geometry.row_shift_um = [2.0, 2.8, 3.6, 4.4]

Keys are scene keys ``section.key`` (README's scene reference), written dotted or quoted. Every point's
scene is loaded and validated before anything is written, so a bad value fails with the scene's own
one-line message. ``run.device`` is not allowed: the executor gives each point its device.
"""
from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import math
import os
import re
import tomllib

from ..errors import InputError
from ..scene import SCENE_NAMES, Scene, field_docs, load_scene, scene_to_dict

_TABLES = ("sweep", "set", "grid")
_SWEEP_KEYS = ("scene", "name")
#: Short names of the usual grid keys in point directory names (others use their key name).
ALIASES = {"flow.capillary_number": "Ca", "geometry.row_shift_um": "dl", "cells.viscosity_ratio": "C",
           "run.seed": "seed"}


@dataclasses.dataclass(frozen=True)
class Point:
    """One grid point: its directory name, the overrides that make it, and its validated scene."""

    name: str
    overrides: dict
    scene: Scene


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated SWEEP.toml. ``scene_ref``: absolute path of the base scene, or a builtin name."""

    path: str
    name: str
    scene_ref: str
    fixed: dict
    grid: dict
    points: tuple[Point, ...]


def load_sweep(path: str) -> Sweep:
    """Read, validate and expand ``path``.

    Raises:
        InputError: unreadable file, unknown table or key, a grid value that is not a non-empty list of
            distinct values, or any point whose scene does not validate.
    """
    try:
        with open(path, "rb") as fh:
            raw = tomllib.loads(fh.read().decode("utf-8"))
    except OSError as e:
        raise InputError("SWEEP", path, f"a readable sweep file ({e.strerror})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise InputError("SWEEP", path, f"a UTF-8 TOML file ({e})") from None
    for table, value in raw.items():
        if table not in _TABLES:
            raise InputError(table, value, _unknown(table, _TABLES, "a table of a sweep file"))
        if not isinstance(value, dict):
            raise InputError(table, value, f"a [{table}] table")
    head = raw.get("sweep", {})
    for key, value in head.items():
        if key not in _SWEEP_KEYS:
            raise InputError(f"sweep.{key}", value, _unknown(key, _SWEEP_KEYS, "a key of [sweep]"))
    ref = head.get("scene")
    if not isinstance(ref, str) or not ref:
        raise InputError("sweep.scene", ref, "a scene file or a builtin scene name (" + ", ".join(SCENE_NAMES) + ")")
    candidate = os.path.join(os.path.dirname(os.path.abspath(path)), ref)
    if os.path.isfile(candidate):
        ref = candidate
    elif ref not in SCENE_NAMES:
        raise InputError("sweep.scene", ref, "a scene file (relative to the sweep file) or a builtin scene ("
                         + ", ".join(SCENE_NAMES) + ")")
    name = head.get("name", os.path.splitext(os.path.basename(path))[0])
    if not isinstance(name, str) or not re.fullmatch(r"[\w.\-]+", name):
        raise InputError("sweep.name", name, "a name of letters, digits, '.', '-' or '_'")
    fixed = _scene_keys("set", raw.get("set", {}))
    grid = _scene_keys("grid", raw.get("grid", {}))
    if not grid:
        raise InputError("grid", {}, "at least one scene key with a list of values")
    for key, value in fixed.items():
        _check_value(f"set.{key}", value)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise InputError(f"grid.{key}", values, "a non-empty list of values")
        for value in values:
            _check_value(f"grid.{key}", value)
        texts = [format_value(v) for v in values]
        if len(set(texts)) != len(texts):
            raise InputError(f"grid.{key}", values, "a list without repeated values")
        if key in fixed:
            raise InputError(f"set.{key}", fixed[key], f"a key not also in [grid] ({key})")
    points, names = [], set()
    for combo in itertools.product(*grid.values()):
        varied = dict(zip(grid, combo))
        overrides = {**fixed, **varied}
        scene = load_scene(ref, [f"{k}={toml_value(v)}" for k, v in overrides.items()])
        name_ = point_name(varied)
        if name_ in names:  # two values that print alike (format_value keeps 17 digits, so only strings)
            raise InputError("grid", varied, "values that give distinct point names")
        names.add(name_)
        points.append(Point(name_, overrides, scene))
    return Sweep(os.path.abspath(path), name, ref, fixed, grid, tuple(points))


def _scene_keys(table: str, values: dict) -> dict:
    """Flatten ``{"flow": {"capillary_number": x}}`` and ``{"flow.capillary_number": x}`` alike and check
    each key against the scene schema."""
    flat = {}
    for key, value in values.items():
        items = value.items() if isinstance(value, dict) and "." not in key else [(None, value)]
        for k, v in items:
            name = key if k is None else f"{key}.{k}"
            if name in flat:  # `run.seed` and `"run.seed"` are one key to the scene: one list would be dropped
                raise InputError(f"{table}.{name}", v, f"{name} given once in [{table}] (dotted, quoted and "
                                 f"[{table}.section] keys name the same scene key)")
            flat[name] = v
    known = {f"{section}.{row['name']}" for section, rows in field_docs().items() for row in rows}
    for key, value in flat.items():
        if key not in known:
            raise InputError(f"{table}.{key}", value, _unknown(key, sorted(known), "a scene key section.key"))
        if key == "run.device":
            raise InputError(f"{table}.{key}", value, "no run.device (the executor gives each point its "
                             "device: --device, --executor)")
    return flat


def _check_value(key: str, value) -> None:
    """A value the workspace can store: TOML scalars and lists, numbers finite (the resolved scene.toml is
    written with ``toml_value`` and point.json is JSON: neither holds nan or inf, a table or a date)."""
    if isinstance(value, list):
        for v in value:
            _check_value(key, v)
    elif isinstance(value, float) and not math.isfinite(value):
        raise InputError(key, value, "a finite number")
    elif not isinstance(value, (bool, int, float, str)):
        raise InputError(key, value, "a number, a string, true/false or a list of them")


def _unknown(name: str, known, what: str) -> str:
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return what + (f"; did you mean '{close[0]}'?" if close else " (" + ", ".join(known) + ")")


def format_value(value) -> str:
    """A value as it appears in a point name: floats in their shortest exact form (2.0 → '2')."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    if isinstance(value, list):
        return "-".join(format_value(v) for v in value)
    return re.sub(r"[^\w.\-]", "_", str(value))


def point_name(varied: dict) -> str:
    """Directory name of a point, e.g. ``Ca0.005_dl2`` (ALIASES) or ``target_umax_um_s1000``."""
    return "_".join(ALIASES.get(k, k.partition(".")[2]) + format_value(v) for k, v in varied.items())


def toml_value(value) -> str:
    """One TOML value (numbers in their exact repr, lists, strings, booleans)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"not a TOML number: {value}")
        return repr(value)
    if isinstance(value, str):
        # JSON's escapes are TOML's; TOML also wants DEL escaped
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise ValueError(f"not a TOML value: {value!r}")


def scene_toml(scene: Scene) -> str:
    """The resolved scene as a TOML scene file (every key written, so it loads back to the same scene)."""
    d = scene_to_dict(scene)
    lines = [f"# resolved scene: {d['source']} with {', '.join(d['overrides']) or 'no overrides'}"]
    for section in ("geometry", "fluid", "cells", "flow", "run", "output"):
        lines += ["", f"[{section}]"] + [f"{k} = {toml_value(v)}" for k, v in d[section].items()]
    return "\n".join(lines) + "\n"
