"""Scene files: TOML in physical units → validated, frozen dataclasses.

A scene has six sections, ``[geometry]``, ``[fluid]``, ``[cells]``, ``[flow]``, ``[run]`` and ``[output]``;
every key is optional and takes the default documented on its field (``metadata["unit"]`` and
``metadata["doc"]``; ``tools/scene_reference.py`` turns them into the README table). Loading is strict:
an unknown key (with a did-you-mean), a wrong type, an out-of-range value, an impossible geometry or a
missing file raises :class:`~warpdld.errors.InputError` naming the key, the value and what is allowed.

Coordinates, in µm. ``dld``: the periodic unit cell [0, λ) × [0, λ) × [0, h] with the post axis along z at
(λ/2, λ/2), plates at z = 0 and z = h, flow along +x, and the periodic image across x shifted by Δλ along
y. ``plates``: the box ``box_um`` periodic in x and y with plates at z = 0 and z = Lz. ``box``: ``box_um``
periodic on all three axes.

Auto values (0 or an empty list, as documented) are filled in when loading, so the resolved scene of
:func:`scene_to_dict`, stored in every output, loads back to the same scene.
"""
import dataclasses
import difflib
import math
import os
import re
import tomllib
import typing
from importlib import resources
from typing import Callable

from .errors import InputError

_SCENE_DIR = resources.files("warpdld") / "scenes"
_MESH_DIR = resources.files("warpdld") / "data"

#: Builtin scenes, ``warpdld/scenes/<name>.toml``; ``warpdld run default`` loads ``default.toml``.
SCENE_NAMES: tuple[str, ...] = tuple(sorted(p.name[:-5] for p in _SCENE_DIR.iterdir()
                                            if p.name.endswith(".toml")))
#: Builtin cell meshes, ``warpdld/data/<name>.npz``, named in scenes as ``builtin:<name>``.
BUILTIN_MESHES: tuple[str, ...] = tuple(sorted(p.name[:-4] for p in _MESH_DIR.iterdir()
                                               if p.name.startswith("rbc_") and p.name.endswith(".npz")))
#: Mesh files accepted as a path in ``cells.mesh`` (read with numpy for .npz, trimesh otherwise).
MESH_SUFFIXES = (".npz", ".off", ".obj", ".ply", ".stl")
#: Field groups ``[output] fields`` may name.
OUTPUT_FIELDS = ("stats", "flow_field", "cell", "particles")


def _circle_distance(dx: float, dy: float, diameter: float) -> float:
    return math.hypot(dx, dy) - 0.5 * diameter


#: Post cross-sections: name → signed distance (µm) from the post surface of a point at offset (dx, dy)
#: from the post axis, given the post diameter D (negative inside). A new shape registers its function
#: here (used for placement checks) and its wall geometry in the walls module.
POST_SHAPES: dict[str, Callable[[float, float, float], float]] = {"circle": _circle_distance}
#: ``cells.cytosol_mass``, the first the default (``warpdld.fluid.CYTOSOL_MASS``; docs/cells.md).
CYTOSOL_MASS_MODES = ("matched", "solvent")


#: Largest step count, interval or step number: the step counter on the device is an int32
#: (``State.step_counter``; the samplers' start steps are int32 kernel arguments too).
MAX_STEPS = 2**31 - 1
#: Largest seed: the membrane-viscosity noise takes it as an int32 (the pair noise keeps its low 32
#: bits, so a larger seed would repeat a smaller one's noise).
MAX_SEED = 2**31 - 1
_STEPS_WHY = "the device's int32 step counter"
#: Largest flow speed [µm/s]: flow.target_umax_um_s, or γ̇h/2 of the shear drive. The fluid chooser
#: keeps Re, Ma and the Courant numbers at any speed, but not the flow's speed over the particles'
#: thermal speed √(k_BT/m), which grows as √u_max, and the viscous heating grows as u_max. Measured on
#: the CPU test scene (dld λ 16, D 5 µm, n 3 µm⁻³, r_c 1.5 µm) over steps 1200-1500 (one viscous time):
#: T_z = m⟨v_z²⟩/k_BT 1.000 ± 0.003 at 1e3, 1e4 and 3e4 µm/s, 1.005 at 1e5 (the 0.5 % the time step is
#: calibrated to, ``warpdld.fluid.FRICTION_COURANT``), 1.010 at 3e5, 1.050 at 1e6; at 1e12, 6e4 by step 300.
MAX_FLOW_SPEED_UM_S = 1.0e5
_SPEED_WHY = ("beyond it the viscous heating exceeds 0.5 % of k_BT: the fluid chooser keeps Re and Ma, not "
              "the flow's speed over the thermal speed")


def _f(default, unit: str, doc: str, **limits):
    """A documented scene field. ``limits``: gt/ge/lt/le bounds, ``why`` (the reason of a bound, shown
    with it), ``choices``, ``lengths`` of a list."""
    return dataclasses.field(default=default, metadata={"unit": unit, "doc": doc, **limits})


@dataclasses.dataclass(frozen=True)
class Geometry:
    """``[geometry]``: the simulation domain and the post of the DLD unit cell (Fig. 1a of the paper)."""

    kind: str = _f("dld", "", "`dld`: one post in a periodic λ×λ×h cell with row shift; `plates`: channel "
                   "between plates normal to z, periodic in x, y; `box`: fully periodic fluid box",
                   choices=("dld", "plates", "box"))
    post_shape: str = _f("circle", "", "cross-section of the post (dld)", choices=tuple(POST_SHAPES))
    spacing_um: float = _f(35.0, "µm", "post distance λ (dld: the unit cell is λ×λ×h)", gt=0)
    post_diameter_um: float = _f(25.0, "µm", "post diameter D (dld), D < λ", gt=0)
    gap_um: float = _f(0.0, "µm", "gap G between posts; 0 = derived λ − D, otherwise it must equal λ − D",
                       ge=0)
    height_um: float = _f(10.0, "µm", "device height h, distance between the confining plates (dld)", gt=0)
    row_shift_um: float = _f(2.0, "µm", "row shift Δλ of the periodic image across x (dld), 0 ≤ Δλ < λ",
                             ge=0)
    box_um: tuple[float, ...] = _f((), "µm", "[Lx, Ly, Lz] for `box` and `plates` (plates at z = 0 and Lz); "
                                   "dld: [] or [λ, λ, h]", lengths=(0, 3), gt=0)


@dataclasses.dataclass(frozen=True)
class Fluid:
    """``[fluid]``: the SDPD solvent (Müller, Fedosov & Gompper 2015), physical viscosity and temperature."""

    number_density_per_um3: float = _f(9.0, "µm⁻³", "particle number density ρ", gt=0)
    viscosity_Pas: float = _f(1.0e-3, "Pa·s", "physical dynamic viscosity η (sets the time unit)", gt=0)
    temperature_K: float = _f(300.0, "K", "temperature T; the energy unit is k_BT", gt=0)
    cutoff_um: float = _f(1.0, "µm", "kernel cutoff radius r_c (1 µm: the validated and viscosity-calibrated "
                          "fluid, docs/fluid.md)", gt=0)
    kernel: str = _f("lucy", "", "SDPD smoothing kernel", choices=("lucy", "wendland_c2"))
    eos_exponent: float = _f(7.0, "", "exponent α of the equation of state p = p0((ρ/ρ0)^α − 1) + b", ge=1)
    eos_p0: float = _f(0.0, "k_BT/µm³", "pressure scale p0; 0 = chosen from mach_target", ge=0)
    eos_b: float = _f(0.0, "k_BT/µm³", "background pressure b; 0 = chosen by the fluid model", ge=0)
    sim_viscosity: float = _f(0.0, "k_BT·τ/µm³", "η in simulation units; 0 = chosen by the fluid model",
                              ge=0)
    bulk_viscosity_ratio: float = _f(2.0 / 3.0, "", "bulk to shear viscosity ζ/η", gt=0, le=5.0 / 3.0)
    spin: bool = _f(True, "", "angular-momentum-conserving SDPD (particle spins)")
    thermal_noise: bool = _f(True, "", "thermal fluctuations of SDPD")
    mach_target: float = _f(0.008, "", "target Mach number u_max/c_s used to choose p0 (the measured equation of state realises about 1.2 × this)", gt=0, lt=1)


@dataclasses.dataclass(frozen=True)
class Cells:
    """``[cells]``: the red blood cell (Fedosov 2010 membrane; Table I of the paper)."""

    count: int = _f(0, "", "number of cells; 0 = flow only", ge=0, le=1)
    mesh: str = _f("builtin:rbc_1000", "", "`builtin:<name>` or a mesh file (path relative to the scene "
                   "file)")
    center_um: tuple[float, ...] = _f((), "µm", "[x, y, z] of the cell centre; [] = upstream of the gap, "
                                      "at mid-height (dld: [0, 0, h/2], in the flow through the gap; the "
                                      "line through the post centres is a stagnation line where a cell "
                                      "crawls), box centre otherwise", lengths=(0, 3))
    orientation_deg: tuple[float, ...] = _f((0.0, 0.0), "°", "[θ, Φ]: inclination in the x-y plane and "
                                            "tilt out of it of the cell axis", lengths=(2,))
    area_um2: float = _f(132.9, "µm²", "membrane area A", gt=0)
    volume_um3: float = _f(90.21, "µm³", "cell volume V", gt=0)
    shear_modulus_uN_m: float = _f(4.67, "µN/m", "membrane shear modulus µ", gt=0)
    bending_kT: float = _f(70.0, "k_BT", "bending rigidity κ", gt=0)
    fvk_number: float = _f(681.5, "", "Föppl-von-Kármán number Γ = µD_r²/κ (informational: the Ca rule "
                           "rescales κ with µ, which keeps it fixed)", gt=0)
    spontaneous_curvature: float = _f(3.0, "", "spontaneous curvature c0 normalised by D_r/2", ge=0)
    x0: float = _f(1.0 / 2.2, "", "WLC ratio l0/lmax of rest to maximum bond length", gt=0, lt=1)
    # defaults: the membrane module's validated set (250 µN/m, 5 µN/m, 250 J/m³) at 300 K
    ka: float = _f(60360.0, "k_BT/µm²", "global area constraint coefficient", gt=0)
    kd: float = _f(1207.0, "k_BT/µm²", "local area constraint coefficient", ge=0)
    kv: float = _f(60360.0, "k_BT/µm³", "global volume constraint coefficient", gt=0)
    viscosity_ratio: float = _f(1.0, "", "C = η_in/η_out of cytosol to solvent", ge=0.5, le=20)
    cytosol_mass: str = _f(CYTOSOL_MASS_MODES[0], "", "`matched`: cytosol particles s × as heavy as the solvent's, s "
                           "their pairs' friction factor for C η (docs/cells.md), so C > 1 keeps the time step; "
                           "`solvent`: the solvent's mass, dt shrinks by that factor",
                           choices=CYTOSOL_MASS_MODES)
    membrane_viscosity_Pas_m: float = _f(0.0, "Pa·s·m", "membrane viscosity; 0 = none", ge=0)


@dataclasses.dataclass(frozen=True)
class Flow:
    """``[flow]``: the driving body force along x and the capillary number."""

    body_force_pN: float = _f(0.0, "pN", "body force per fluid particle along x; 0 = chosen from "
                              "target_umax_um_s; a larger one scales the design flow, which must keep Re < 0.3 "
                              "and Ma < 0.01 (Ma < 1 with run.force)", ge=0)
    target_umax_um_s: float = _f(1000.0, "µm/s", "maximum velocity in the gap the body force is chosen for",
                                 gt=0, le=MAX_FLOW_SPEED_UM_S, why=_SPEED_WHY)
    capillary_number: float = _f(0.0, "", "Ca = γ̇ηD_r/µ with γ̇ = u_max/G (or flow.shear_rate_per_s); "
                                 "> 0 sets µ (and κ, ka, kd, kv by the same factor, Γ fixed); 0 = use "
                                 "shear_modulus_uN_m", ge=0)
    zero_lateral_flux: bool = _f(True, "", "adaptive force along y keeps the net flux along y zero")
    drive: str = _f("body_force", "", "`body_force` (pressure-driven flow along x) or `shear` (plates "
                    "only: plane Couette flow, the top plate moving at +γ̇h/2 and the bottom one at "
                    "−γ̇h/2 along x, no body force)", choices=("body_force", "shear"))
    shear_rate_per_s: float = _f(0.0, "1/s", "γ̇ of the `shear` drive (> 0 there, with γ̇h/2 at most the "
                                 "largest target_umax_um_s; it also sets Ca)", ge=0)
    prerun_steps: int = _f(0, "steps", "length of the flow-only pre-run of a cell run (a cell and the "
                           "`body_force` drive in dld or plates): the flow is developed without the "
                           "cell, u_max and U_ave are measured in its last third (they set Ca and "
                           "u_RBC/U_ave), the body force is rescaled if u_max misses target_umax_um_s "
                           "by > 5 %, and the cell is placed into it; 0 = six viscous times G²ρ/η. "
                           "Cached (`warpdld run --flow-cache`)", ge=0, le=MAX_STEPS, why=_STEPS_WHY)


@dataclasses.dataclass(frozen=True)
class Run:
    """``[run]``: time step, length, seed, device and checkpoints."""

    dt_s: float = _f(0.0, "s", "time step in physical time, at most the stability limit the chooser "
                     "picks (a larger one is refused); 0 = that limit", ge=0)
    steps: int = _f(0, "", "number of steps; 0 = no step limit. The run stops at the first reached of "
                    "steps, time_s, rows and the verdict (`-o run.steps=N` caps any run)", ge=0, le=MAX_STEPS,
                    why=_STEPS_WHY)
    time_s: float = _f(0.0, "s", "physical time to simulate; 0 = no time limit", ge=0)
    rows: int = _f(0, "", "rows of posts the cell crosses before the run ends (dld with a cell); 0 = 2n, "
                   "n = λ/Δλ (the paper's I_d needs at least 2n rows)", ge=0, le=MAX_STEPS,
                   why="a row takes at least one step of the int32 step counter")
    verdict: bool = _f(True, "", "end a dld cell run as soon as the verdict rule decides its mode (a "
                       "zigzag confirmed by two lane switches at most n+1 rows apart; docs/cells.md); "
                       "false = run to `rows`")
    stall_timeout_s: float = _f(0.0, "s", "watchdog: wall-clock time without a report after which the "
                                "run ends with exit 3 and a checkpoint of the last good report; 0 = "
                                "ten times the slowest report interval so far, at least 600 s", ge=0)
    seed: int = _f(1, "", "seed of the thermal noise and of the initial particle positions", ge=0,
                   le=MAX_SEED, why="the membrane noise takes an int32 seed")
    device: str = _f("auto", "", "`auto` (first CUDA device, else cpu), `cpu`, `cuda` or `cuda:N`; "
                     "`--device` overrides it")
    checkpoint_interval: int = _f(10000, "steps", "steps between checkpoints (one is always written at "
                                  "the end); 0 = only at the end", ge=0, le=MAX_STEPS, why=_STEPS_WHY)
    force: bool = _f(False, "", "start even when Re ≥ 0.3 or Ma ≥ 0.01")


@dataclasses.dataclass(frozen=True)
class Output:
    """``[output]``: what goes into the HDF5 file (layout in ``warpdld/io/h5.py``) and how often."""

    interval: int = _f(1000, "steps", "steps between reports", gt=0, le=MAX_STEPS, why=_STEPS_WHY)
    fields: tuple[str, ...] = _f(("stats", "flow_field", "cell"), "", "groups to write, a subset of "
                                 + ", ".join(f"`{n}`" for n in OUTPUT_FIELDS) + " (cell: only with a cell)",
                                 choices=OUTPUT_FIELDS)
    h5_name: str = _f("out.h5", "", "HDF5 file name inside the output directory")
    usd: bool = _f(False, "", "also export a USD trajectory at the end of the run")
    usd_interval: int = _f(0, "steps", "steps between USD frames, a multiple of interval; 0 = interval",
                           ge=0, le=MAX_STEPS, why=_STEPS_WHY)
    flow_grid_um: float = _f(1.0, "µm", "bin size of the averaged flow field", gt=0)
    flow_average_start_step: int = _f(-1, "steps", "first step of the time-averaged flow field and of "
                                      "the final flow analysis; -1 = two viscous times G²ρ/η (the flow "
                                      "has developed by then)", ge=-1, le=MAX_STEPS, why=_STEPS_WHY)


_SECTIONS: dict[str, type] = {"geometry": Geometry, "fluid": Fluid, "cells": Cells, "flow": Flow,
                              "run": Run, "output": Output}


@dataclasses.dataclass(frozen=True)
class Scene:
    """A validated scene: every auto value resolved. ``source`` is the file or builtin name it came from."""

    geometry: Geometry
    fluid: Fluid
    cells: Cells
    flow: Flow
    run: Run
    output: Output
    source: str = "<defaults>"
    overrides: tuple[str, ...] = ()

    @property
    def box_um(self) -> tuple[float, float, float]:
        """Domain size [Lx, Ly, Lz] in µm."""
        return self.geometry.box_um

    @property
    def flow_speed_um_s(self) -> float:
        """The largest flow speed the drive aims at [µm/s]: flow.target_umax_um_s, or γ̇h/2 (shear)."""
        if self.flow.drive == "shear":
            return 0.5 * self.flow.shear_rate_per_s * self.box_um[2]
        return self.flow.target_umax_um_s

    @property
    def flow_shear_rate_per_s(self) -> float:
        """The shear rate of the capillary number [1/s]: u_max/G (G the gap, or the plate distance), or
        γ̇ of the shear drive."""
        if self.flow.drive == "shear":
            return self.flow.shear_rate_per_s
        gap = self.geometry.gap_um if self.geometry.kind == "dld" else self.box_um[2]
        return self.flow.target_umax_um_s / gap

    @property
    def cell_radius_um(self) -> float:
        """Bounding radius of the cell, √(A/2π) µm: a flat disc of area A/2 per face bounds a discocyte."""
        return math.sqrt(self.cells.area_um2 / (2.0 * math.pi))


def field_docs() -> dict[str, list[dict]]:
    """Per section, one dict per key: name, allowed (type and range), default, unit, doc (for the README
    reference table)."""
    out = {}
    for name, cls in _SECTIONS.items():
        hints = typing.get_type_hints(cls)
        out[name] = [{"name": f.name, "allowed": _allowed(hints[f.name], {**f.metadata, "unit": ""}),
                      "default": f.default,
                      "unit": f.metadata["unit"], "doc": f.metadata["doc"]} for f in dataclasses.fields(cls)]
    return out


def load_scene(path_or_name: str, overrides: list[str] | tuple[str, ...] = ()) -> Scene:
    """Read a scene file (or a builtin scene from :data:`SCENE_NAMES`), apply ``section.key=value``
    overrides (TOML value syntax; a bare word is a string) and validate it.

    Raises:
        InputError: a missing, unreadable or malformed file, a bad override or an invalid value.
    """
    if os.path.exists(path_or_name) or path_or_name not in SCENE_NAMES:
        if not os.path.isfile(path_or_name):
            raise InputError("scene", path_or_name, "a TOML file or a builtin scene ("
                             + ", ".join(SCENE_NAMES) + ")")
        try:
            with open(path_or_name, "rb") as fh:
                text = fh.read().decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise InputError("scene", path_or_name, f"a readable UTF-8 TOML file ({e})") from None
        base = os.path.dirname(os.path.abspath(path_or_name))
    else:
        text = (_SCENE_DIR / f"{path_or_name}.toml").read_text(encoding="utf-8")
        base = os.getcwd()
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("scene", path_or_name, f"valid TOML ({e})") from None
    # a relative mesh path in the file is relative to the file; one given by -o, to the working directory
    mesh = raw.get("cells", {}).get("mesh") if isinstance(raw.get("cells"), dict) else None
    if isinstance(mesh, str) and not mesh.startswith("builtin:"):
        raw["cells"]["mesh"] = os.path.join(base, mesh)
    for item in overrides:
        _apply_override(raw, item)
    return _build(raw, source=path_or_name, overrides=tuple(overrides))


def scene_to_dict(scene: Scene) -> dict:
    """The resolved scene as plain JSON-serialisable data (lists for tuples), stored in every output."""
    d = {name: {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(getattr(scene, name)).items()} for name in _SECTIONS}
    d["source"], d["overrides"] = scene.source, list(scene.overrides)
    return d


def scene_from_dict(d: dict) -> Scene:
    """Rebuild and re-validate a scene from :func:`scene_to_dict` output (e.g. an output's config)."""
    d = dict(d)
    source, overrides = d.pop("source", "<dict>"), tuple(d.pop("overrides", ()))
    return _build(d, source=source, overrides=overrides)


def _apply_override(raw: dict, item: str) -> None:
    key, sep, text = item.partition("=")
    section, dot, name = key.strip().partition(".")
    if not sep or not dot or not section or not name or "." in name:
        raise InputError("-o", item, "section.key=value, e.g. run.steps=10")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if not re.fullmatch(r"[^\s\"'\[\]{}=,]+", text.strip()):
            raise InputError("-o", item, "a TOML value (number, true/false, \"string\", [list]) or a bare "
                             "word") from None
        value = text.strip()
    table = raw.setdefault(section, {})
    if not isinstance(table, dict):
        raise InputError(section, table, "a [section] table")
    table[name] = value


def _build(raw: dict, source: str, overrides: tuple[str, ...]) -> Scene:
    for name, table in raw.items():
        if name not in _SECTIONS:
            raise InputError(name, table, _unknown(name, _SECTIONS, "a section name"))
        if not isinstance(table, dict):
            raise InputError(name, table, "a [section] table")
    parts = {name: _section(name, cls, raw.get(name, {})) for name, cls in _SECTIONS.items()}
    parts["geometry"] = _resolve_geometry(parts["geometry"], parts["fluid"])
    scene = Scene(**parts, source=source, overrides=overrides)
    scene = dataclasses.replace(scene, cells=_resolve_cells(scene))
    _check_run(scene)
    _check_output(scene)
    _check_flow(scene)
    return scene


def _unknown(name: str, known, what: str) -> str:
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else " (" + ", ".join(known) + ")"
    return what + hint


def _section(section: str, cls: type, table: dict):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for name, value in table.items():
        key = f"{section}.{name}"
        if name not in fields:
            raise InputError(key, value, _unknown(name, fields, f"a key of [{section}]"))
        values[name] = _coerce(key, value, hints[name], fields[name].metadata)
    return cls(**values)


def _type_name(tp, meta) -> str:
    if typing.get_origin(tp) is tuple:
        item = "strings" if typing.get_args(tp)[0] is str else "numbers"
        lengths = meta.get("lengths")
        n = " or ".join(str(n) for n in lengths) + " " if lengths else ""
        return f"a list of {n}{item}"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[tp]


def _allowed(tp, meta) -> str:
    """What a field accepts, in words, e.g. 'a number > 0 [µm]'."""
    text = _type_name(tp, meta)
    if "choices" in meta:
        opts = ", ".join(repr(c) for c in meta["choices"])
        text = f"{text} among {opts}" if typing.get_origin(tp) is tuple else f"one of {opts}"
    bounds = [f"{op} {meta[k] if tp is int else format(meta[k], 'g')}"
              for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")) if k in meta]
    if bounds:
        text += (", each " if typing.get_origin(tp) is tuple else " ") + " and ".join(bounds)
    if "why" in meta:
        text += f" ({meta['why']})"
    return text + (f" [{meta['unit']}]" if meta.get("unit") else "")


def _coerce(key: str, value, tp, meta):
    """Check the type and range of one value; ints are accepted for floats, lists become tuples."""
    bad = InputError(key, value, _allowed(tp, meta))
    if typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        if not isinstance(value, list) or ("lengths" in meta and len(value) not in meta["lengths"]):
            raise bad
        return tuple(_scalar(bad, v, item, meta) for v in value)
    return _scalar(bad, value, tp, meta)


def _scalar(bad: InputError, value, tp, meta):
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            raise bad from None
        if not math.isfinite(value):
            raise bad
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
    elif not isinstance(value, tp):
        raise bad
    if "choices" in meta and value not in meta["choices"]:
        raise bad
    for k, ok in (("gt", lambda a, b: a > b), ("ge", lambda a, b: a >= b),
                  ("lt", lambda a, b: a < b), ("le", lambda a, b: a <= b)):
        if k in meta and not ok(value, meta[k]):
            raise bad
    return value


#: Most particles a scene may ask for (n × box volume): about 80 GB of device memory with the Verlet
#: list, beyond the largest card; a guard against a mistyped length before anything is allocated.
MAX_PARTICLES = 2.0e8


def _check_size(key: str, value, lengths, fluid: Fluid) -> None:
    count = fluid.number_density_per_um3 * math.prod(lengths)
    if count > MAX_PARTICLES:
        raise InputError(key, value, f"a domain of at most {MAX_PARTICLES:.0e} particles (this one: "
                         f"{count:.3g} = fluid.number_density_per_um3 × {' × '.join(f'{v:g}' for v in lengths)} µm³)")


def _resolve_geometry(g: Geometry, fluid: Fluid) -> Geometry:
    rc = fluid.cutoff_um
    if g.kind == "dld":
        lam, d, h = g.spacing_um, g.post_diameter_um, g.height_um
        if d >= lam:
            raise InputError("geometry.post_diameter_um", d, f"< spacing_um = {lam:g} [µm]")
        if g.gap_um and abs(g.gap_um - (lam - d)) > 1e-6:
            raise InputError("geometry.gap_um", g.gap_um,
                             f"spacing_um - post_diameter_um = {lam - d:g} [µm], or 0 to derive it")
        if g.row_shift_um >= lam:
            raise InputError("geometry.row_shift_um", g.row_shift_um, f"< spacing_um = {lam:g} [µm]")
        if lam <= 2 * rc:
            raise InputError("geometry.spacing_um", lam,
                             f"> 2 × fluid.cutoff_um = {2 * rc:g} [µm] (periodic x and y)")
        if lam - d <= rc:
            raise InputError("geometry.post_diameter_um", d, f"< spacing_um − fluid.cutoff_um = {lam - rc:g} "
                             "[µm] (a gap wider than the kernel cutoff)")
        if h <= rc:
            raise InputError("geometry.height_um", h, f"> fluid.cutoff_um = {rc:g} [µm] (plates farther apart "
                             "than the kernel cutoff)")
        _check_size("geometry.height_um" if h > lam else "geometry.spacing_um", h if h > lam else lam,
                    (lam, lam, h), fluid)
        box = (lam, lam, h)
        if g.box_um and any(abs(a - b) > 1e-9 for a, b in zip(g.box_um, box)):
            raise InputError("geometry.box_um", list(g.box_um),
                             f"[] or [λ, λ, h] = {list(box)} for kind 'dld' [µm]")
        return dataclasses.replace(g, gap_um=lam - d, box_um=box)
    if not g.box_um:
        raise InputError("geometry.box_um", [], f"[Lx, Ly, Lz] for kind '{g.kind}' [µm]")
    periodic = "xyz" if g.kind == "box" else "xy"
    for axis, length in zip(periodic, g.box_um):
        if length <= 2 * rc:
            raise InputError("geometry.box_um", list(g.box_um),
                             f"L{axis} > 2 × fluid.cutoff_um = {2 * rc:g} on periodic axis {axis} [µm]")
    if g.kind == "plates" and g.box_um[2] <= rc:
        raise InputError("geometry.box_um", list(g.box_um), f"Lz > fluid.cutoff_um = {rc:g} (plates farther "
                         "apart than the kernel cutoff) [µm]")
    _check_size("geometry.box_um", list(g.box_um), g.box_um, fluid)
    return g


def _resolve_cells(scene: Scene):
    """Check the mesh, place the cell (auto centre) and check that its bounding sphere fits."""
    c, g = scene.cells, scene.geometry
    if c.mesh.startswith("builtin:"):
        if c.mesh[8:] not in BUILTIN_MESHES:
            raise InputError("cells.mesh", c.mesh, "one of " + ", ".join(f"'builtin:{n}'" for n in
                                                                     BUILTIN_MESHES) + " or a mesh file")
    elif not c.mesh.lower().endswith(MESH_SUFFIXES):
        raise InputError("cells.mesh", c.mesh, "a mesh file ending in " + ", ".join(MESH_SUFFIXES))
    else:
        shown = os.path.relpath(c.mesh)  # as the user wrote it, when below the working directory
        shown = c.mesh if shown.startswith("..") else shown
        if not os.path.isfile(c.mesh) or not os.access(c.mesh, os.R_OK):
            raise InputError("cells.mesh", shown, "an existing, readable mesh file")
        if c.count:  # its contents, before a run makes anything (the builder loads it again)
            from .rbc_mesh import load_cell_mesh

            try:
                load_cell_mesh(c.mesh)
            except InputError as e:
                raise InputError(e.key, shown, e.allowed) from None
    lx, ly, lz = g.box_um
    if not c.center_um:
        center = (0.0, 0.0, 0.5 * lz) if g.kind == "dld" else (0.5 * lx, 0.5 * ly, 0.5 * lz)
        c = dataclasses.replace(c, center_um=center)
    if c.count == 0:
        return c
    r, (x, y, z) = scene.cell_radius_um, c.center_um
    where = f"a centre with the cell's bounding sphere (radius {r:.2f} µm)"
    if not all(0 <= p < length for p, length in zip(c.center_um, g.box_um)):
        raise InputError("cells.center_um", list(c.center_um), f"{where} inside the box {list(g.box_um)}")
    if g.kind == "box" and 2 * r >= min(g.box_um):
        raise InputError("cells.center_um", list(c.center_um), f"{where} smaller than the box "
                         f"{list(g.box_um)}")
    if g.kind != "box" and min(z, lz - z) < r:
        raise InputError("cells.center_um", list(c.center_um), f"{where} clear of the walls at z = 0 and "
                         f"z = {lz:g} [µm]")
    if g.kind == "dld":
        lam, shift, dist = g.spacing_um, g.row_shift_um, POST_SHAPES[g.post_shape]
        gap = min(dist(x - 0.5 * lam - i * lam, y - 0.5 * lam - j * lam - i * shift, g.post_diameter_um)
                  for i in (-1, 0, 1) for j in (-1, 0, 1))
        if gap < r:
            inside = "inside the post" if gap < 0 else f"{gap:.2f} µm from the post surface"
            raise InputError("cells.center_um", list(c.center_um), f"{where} clear of the post (its "
                             f"centre is {inside})")
    return c


#: Shortest flow-only pre-run: each half of its averaging third must hold a flow sample (every 10 steps).
MIN_PRERUN_STEPS = 60


def _check_flow(scene: Scene) -> None:
    f = scene.flow
    if 0 < f.prerun_steps < MIN_PRERUN_STEPS:
        raise InputError("flow.prerun_steps", f.prerun_steps, f"0 (auto) or >= {MIN_PRERUN_STEPS} (each half of "
                         "the averaged last third needs a flow sample, taken every 10 steps)")
    if f.drive == "shear" and scene.geometry.kind != "plates":
        raise InputError("flow.drive", f.drive, f"`body_force` for geometry.kind = {scene.geometry.kind!r} "
                         "(`shear` needs plates)")
    if f.drive == "shear" and not f.shear_rate_per_s > 0.0:
        raise InputError("flow.shear_rate_per_s", f.shear_rate_per_s, "> 0 with flow.drive = `shear`")
    if scene.flow_speed_um_s > MAX_FLOW_SPEED_UM_S:  # the shear drive's plates (target_umax_um_s: a field bound)
        limit = 2 * MAX_FLOW_SPEED_UM_S / scene.box_um[2]
        raise InputError("flow.shear_rate_per_s", f.shear_rate_per_s, f"<= {limit:.4g} [1/s]: plates at ±γ̇h/2 "
                         f"<= {MAX_FLOW_SPEED_UM_S:g} µm/s ({_SPEED_WHY})")


def _check_run(scene: Scene) -> None:
    run = scene.run
    cell_rows = scene.geometry.kind == "dld" and scene.cells.count > 0 and scene.geometry.row_shift_um > 0
    if run.steps == 0 and run.time_s == 0 and not cell_rows:
        raise InputError("run.steps", 0, "> 0, or run.time_s > 0 (only a dld cell run with Δλ > 0 ends "
                         "by itself, at its verdict)")
    if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", run.device):
        raise InputError("run.device", run.device, "'auto', 'cpu', 'cuda' or 'cuda:N'")


def _check_output(scene: Scene) -> None:
    out = scene.output
    if len(set(out.fields)) != len(out.fields):
        raise InputError("output.fields", list(out.fields), "a list without repeated names")
    if not re.fullmatch(r"[\w.\-]+\.h5", out.h5_name):
        raise InputError("output.h5_name", out.h5_name, "a file name (no directory) ending in .h5")
    if out.usd_interval % out.interval:
        raise InputError("output.usd_interval", out.usd_interval,
                         f"0 or a multiple of output.interval = {out.interval}")
    if out.flow_grid_um > min(scene.box_um):
        raise InputError("output.flow_grid_um", out.flow_grid_um,
                         f"<= the smallest box side {min(scene.box_um):g} [µm]")
