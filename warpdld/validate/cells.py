"""The cell in the fluid: ``cell-in-fluid``, ``cell-at-rest``, and the cell in simple shear: ``shear-tumbling``,
``shear-tank-treading``, ``shear-sweep``.

One RBC (the 1000-vertex membrane, Table I moduli) at rest in a 12 µm periodic box of SDPD fluid at
9 µm⁻³, in equilibrium: no flow, so every check has an exact expectation.

- ``membrane_temperature_kT``: the vertices' kinetic temperature, averaged over the run after a
  warm-up of 200 steps; the coupling's noise and friction, the bounce and the membrane forces must
  leave it at the fluid's k_BT (tolerance 3 %).
- ``fluid_temperature_kT``: the same for the fluid (1 %).
- ``relabelled_fluid``: fluid particles on the wrong side at the end, by a fresh winding-number
  labelling against the types carried since the build (expected 0: bounce-back lost none).
- ``momentum_drift``: |ΔP| of everything over √(N m k_BT) (the thermal momentum scale; 1e-4).
- ``area_deviation_max``, ``volume_deviation_max``: worst |A/A0 − 1|, |V/V0 − 1| sampled (1 %).

quick: 1 000 steps; full: 20 000 steps (a GPU).

``cell-at-rest``: the same cell at rest in the same box for long: no fluid particle may change side
(the carried inner/outer labels against a fresh winding-number labelling, checked ten times over the
run) and area and volume stay within 1 %. quick: 200 steps (CPU, about 30 s on an idle 2-core CPU);
full: 100 000 steps (a GPU: 25 s at 4 000 steps/s).

The cell in simple shear (``scenes/rbc_shear.toml``: plane Couette flow between plates moving at
∓γ̇h/2 along x, gradient along z, the cell at mid-height lying flat, n along z): the motion is
measured by ``warpdld.analysis.tank_treading`` from frames of the unwrapped vertices every 0.05 of
strain (a multiple of 20 steps), after a transient. The run is in strain units γ̇t: at the production
resolution (h = 12 µm, Re = 0.2 on the plate distance) one unit of strain takes 1/(γ̇ dt) = 6 350 steps
at the time step of friction Courant number 1.5, for any γ̇ and η (the time step shrinks as γ̇ or η
grows; the cases compute the steps from the strain). Box 24 × 16 × 12 µm (49 456 particles): the 8.6 µm
cell is 15 and 7 µm from its periodic images; confinement D/h = 0.7. The shear rate in f/γ̇ is the
plates' (the ``couette`` case measures the bulk's at 1 within 5 %).

- ``shear-tumbling``: η = 1 mPa·s, C = 1, γ̇ = 200 s⁻¹ and Ca = γ̇ηD_r/µ = 0.01 (µ = 130 µN/m: a stiff
  cell; κ, k_a, k_d, k_v scaled with µ). Rows: area and volume within 1 % (the membrane stayed
  whole; in each shear case); the mode is TU; the tumbling frequency over γ̇ against
  Jeffery's for a spheroid on the orbit the cell follows, 1/(2π(r + 1/r)) with r fitted to θ(t)
  (``tank_treading.fit_orbit_aspect_ratio``; the value with the shape's c/a is in the row too),
  within 20 %: Jeffery's body is unbounded, here the plates are 1.7 µm from the rim of the upright
  cell (D/h = 0.7), which slows its turn. Thermal noise is negligible (rotational Péclet number
  ~10⁴). Full: 42 strain units (two turns: 2π(r + 1/r) = 20.6 for r = 0.34) after a transient of 1
  (273 000 steps, 68 s at 4 000 steps/s).
- ``shear-tank-treading``: the cells of Fischer (1980) in their medium: η = 23 mPa·s, C = 0.5 (the
  smallest the scene allows; his 10 cP cytoplasm in 23 cP is 0.43), Table I moduli (µ = 4.67 µN/m), at
  his γ̇ = 70 s⁻¹ (Ca = 2.24). Rows: the mode is TT; f_TT/γ̇ against Fischer's at that shear rate and
  against Tran-Son-Tay et al. (1984, young cells in 35 mPa·s) interpolated at it, each within 30 %:
  the experiments themselves spread by that much (f/γ̇ = 0.030–0.040 rev in Fischer's table, 0.029
  and 0.035 for old and young cells in Tran-Son-Tay's, ±5 % SD within one shear rate), the model has
  no membrane viscosity (which slows tank-treading) and C = 0.5 instead of 0.29–0.43.
  ``--reference tran-son-tay`` runs in their 35 mPa·s medium at 57.1 s⁻¹ instead. Full: 26 strain
  units (about 330° of membrane turn) after a transient of 4 (190 000 steps, 48 s at 4 000 steps/s).
- ``shear-sweep``: the same at each of the reference's shear rates (default Fischer's seven, 28 to
  575 s⁻¹, Ca = 0.9 to 18): one row per shear rate (f_TT/γ̇ against the reference's value there, 30 %,
  the mode TT and the membrane whole), one for the slope of f_TT against γ̇ through the origin
  against the reference's, and a PNG of f_TT/γ̇ against γ̇ with both data sets (``--png``). Full: 17 strain units after 3 per
  point (127 000 steps, 32 s per point at 4 000 steps/s, under 4 min for seven; ``--shear-rates
  "28;70"`` runs a subset).

quick (CPU): a 12 × 10 × 10 µm box (13 960 particles), 60 steps (0.004 of a unit of strain; about
10 s of stepping and 10–30 s of building, the first time a medium's fluid block is equilibrated): the
rows are produced and the analysis runs, but no mode can be decided at that length (the rows say
``undecided`` and fail); the GPU rows at full size are the validation. ``--steps N`` overrides the
length, ``--trajectory FILE.npz`` saves the frames (vertices, steps, triangles, dt_s, shear rate, Ca)
for ``tools/plot_shear.py``.
"""
from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from ..builder import build
from ..errors import InputError
from ..io.paths import check_output_path
from ..kernels.particle_types import FLUID_INNER
from ..scene import scene_from_dict
from ..simulation import Simulation
from . import Row, check, register

BOX_UM = 12.0
WARMUP_STEPS = 200
SAMPLE_EVERY = 20


@register("cell-in-fluid")
def cell_in_fluid(device: str, quick: bool, steps: int = 0, viscosity_ratio: float = 1.0, cytosol_mass: str = "",
                  **opts) -> list[Row]:
    """A cell in a 12 µm box of fluid at the chooser's time step: membrane, solvent and cytosol at k_BT,
    no fluid relabelled, momentum kept, area and volume within 1 %. Options: ``steps`` (0: 1 000 quick,
    20 000 full), ``viscosity_ratio`` C and ``cytosol_mass`` ("": the default) as in ``[cells]``."""
    steps = int(steps) or (1000 if quick else 20000)
    if steps <= WARMUP_STEPS:
        raise InputError("--steps", steps, f"more than the {WARMUP_STEPS} warm-up steps")
    c = {"count": 1, "viscosity_ratio": float(viscosity_ratio), **({"cytosol_mass": cytosol_mass} if cytosol_mass else {})}
    try:
        scene = scene_from_dict({"geometry": {"kind": "box", "box_um": [BOX_UM] * 3}, "cells": c,
                                 "run": {"steps": steps}, "source": "cell-in-fluid"})
    except InputError as e:  # the [cells] rules, named by this case's options
        option = {"cells.viscosity_ratio": "--viscosity-ratio", "cells.cytosol_mass": "--cytosol-mass"}.get(e.key)
        if option is None:
            raise
        raise InputError(option, e.value, e.allowed) from None
    t0 = time.perf_counter()
    model, state, _, meta = build(scene, device)
    cells, params = meta["cells"], meta["params"]
    sim = Simulation(model, state, params, device=device, seed=scene.run.seed, cells=cells)
    off = cells.vertex_offset
    mass = model.particle_mass.numpy().astype(np.float64)
    p0 = (mass[:, None] * state.particle_v.numpy()).sum(axis=0)
    t_membrane, t_fluid, t_cytosol, area_dev, volume_dev = [], [], [], 0.0, 0.0
    done = 0
    while done < steps:
        chunk = min(SAMPLE_EVERY, steps - done)
        sim.run(chunk)
        done += chunk
        if done <= WARMUP_STEPS:
            continue
        # the fluid is reordered in place (Simulation.reorder), its masses and types with it
        v, mass = state.particle_v.numpy().astype(np.float64), model.particle_mass.numpy().astype(np.float64)
        inner = model.particle_type.numpy()[:off] == FLUID_INNER
        kinetic = mass * (v**2).sum(axis=1) / (3.0 * params.kT)
        t_membrane.append(kinetic[off:].mean())
        t_fluid.append(kinetic[:off][~inner].mean())
        t_cytosol.append(kinetic[:off][inner].mean())
        r = cells.report(sim)
        area_dev, volume_dev = max(area_dev, r["area_deviation"]), max(volume_dev, r["volume_deviation"])
    v, mass = state.particle_v.numpy().astype(np.float64), model.particle_mass.numpy().astype(np.float64)
    drift = float(np.abs((mass[:, None] * v).sum(axis=0) - p0).max())
    thermal = math.sqrt(mass.sum() * params.kT)
    carried = wp.clone(model.particle_type)
    cells.bounce.label_fluid(carried, model.particle_replica, state.particle_x)
    relabelled = int((carried.numpy() != model.particle_type.numpy()).sum())
    counters = cells.bounce.counters.numpy()
    info = dict(quick=quick, steps=steps, particles=model.particle_count, membrane_vertices=cells.membrane.vertex_count,
                inner_fluid=meta["inner_fluid_count"], coupling_gamma=cells.gamma, dt=params.dt,
                viscosity_ratio=params.inner_viscosity_ratio, cytosol_mass=params.cytosol_mass,
                inner_mass_scale=params.inner_mass_scale,
                bounces=int(counters[0]), bounce_fallbacks=int(counters[1]), samples=len(t_membrane),
                seconds=round(time.perf_counter() - t0, 1))
    sem = lambda s: float(np.std(s) / math.sqrt(len(s)))  # noqa: E731  (naive: samples are correlated)
    return [
        check("cell-in-fluid", "membrane_temperature_kT", np.mean(t_membrane), 1.0, "k_BT", 0.03,
              standard_error_naive=sem(t_membrane), **info),
        check("cell-in-fluid", "fluid_temperature_kT", np.mean(t_fluid), 1.0, "k_BT", 0.01,
              standard_error_naive=sem(t_fluid), **info),
        check("cell-in-fluid", "cytosol_temperature_kT", np.mean(t_cytosol), 1.0, "k_BT", 0.03,
              standard_error_naive=sem(t_cytosol), **info),
        check("cell-in-fluid", "relabelled_fluid", relabelled, 0.0, "particles", 0.0, **info),
        check("cell-in-fluid", "momentum_drift", drift / thermal, 0.0, "", 1e-4, **info),
        check("cell-in-fluid", "area_deviation_max", area_dev, 0.0, "", 0.01, **info),
        check("cell-in-fluid", "volume_deviation_max", volume_dev, 0.0, "", 0.01, **info),
    ]


def _relabelled(cells, model, state) -> int:
    """Fluid particles whose carried inner/outer type differs from a fresh winding-number labelling."""
    fresh = wp.clone(model.particle_type)
    cells.bounce.label_fluid(fresh, model.particle_replica, state.particle_x)
    return int((fresh.numpy() != model.particle_type.numpy()).sum())


@register("cell-at-rest")
def cell_at_rest(device: str, quick: bool, steps: int = 0, seed: int = 1) -> list[Row]:
    """A cell at rest in a 12 µm box of fluid for long: no fluid particle changes side, area and volume
    within 1 %. Options: ``steps`` (0: 200 quick, 100 000 full), ``seed``."""
    steps = int(steps) or (200 if quick else 100_000)
    if steps < 20:
        raise InputError("--steps", steps, "at least 20 steps (0: the default)")
    scene = scene_from_dict({"geometry": {"kind": "box", "box_um": [BOX_UM] * 3}, "cells": {"count": 1},
                             "run": {"steps": steps, "seed": int(seed)}, "source": "cell-at-rest"})
    t0 = time.perf_counter()
    model, state, _, meta = build(scene, device)
    cells = meta["cells"]
    sim = Simulation(model, state, meta["params"], device=device, seed=scene.run.seed, cells=cells)
    checks = 10
    sample = max(20, (steps // 200) // 20 * 20)  # area and volume ~200 times a run, in whole captured blocks
    relabelled, area_dev, volume_dev, done = [], 0.0, 0.0, 0
    while done < steps:
        chunk = min(sample, steps - done)
        before = done * checks // steps
        sim.run(chunk)
        done += chunk
        r = cells.report(sim)
        area_dev, volume_dev = max(area_dev, r["area_deviation"]), max(volume_dev, r["volume_deviation"])
        if done * checks // steps > before:
            relabelled.append(_relabelled(cells, model, state))
    counters = cells.bounce.counters.numpy()
    info = dict(quick=quick, steps=steps, seed=int(seed), device=str(sim.device), particles=model.particle_count,
                inner_fluid=meta["inner_fluid_count"], relabelled_per_check=relabelled,
                bounces=int(counters[0]), bounce_fallbacks=int(counters[1]),
                time_s=steps * meta["params"].dt * meta["units"].time_s, seconds=round(time.perf_counter() - t0, 1))
    return [
        check("cell-at-rest", "relabelled_fluid_max", max(relabelled), 0.0, "particles", 0.0, **info),
        check("cell-at-rest", "area_deviation_max", area_dev, 0.0, "", 0.01, **info),
        check("cell-at-rest", "volume_deviation_max", volume_dev, 0.0, "", 0.01, **info),
    ]


# --------------------------------------------------------------------------------------------------
# the cell in simple shear

#: The shear scene of ``scenes/rbc_shear.toml`` (tests/test_shear_validation.py keeps them equal).
SHEAR_SCENE = {
    "geometry": {"kind": "plates", "box_um": [24.0, 16.0, 12.0]},
    "fluid": {"number_density_per_um3": 9.0, "viscosity_Pas": 1.0e-3, "temperature_K": 300.0},
    "cells": {"count": 1, "mesh": "builtin:rbc_1000", "center_um": [12.0, 8.0, 6.0], "orientation_deg": [0.0, 90.0]},
    "flow": {"drive": "shear", "shear_rate_per_s": 200.0, "capillary_number": 0.3, "zero_lateral_flux": False},
}
QUICK_SHEAR_BOX_UM = (12.0, 10.0, 10.0)
QUICK_SHEAR_STEPS = 60
#: Strain between two frames of the vertices (rounded to whole captured blocks of 20 steps).
FRAME_STRAIN = 0.05

#: Fischer, Biophys. J. 32, 863 (1980), Table I: γ̇ [1/s], tank-treading frequency f [rev/s]; one cell
#: in 23 cP dextran–saline (../shared/reference/tank_treading_fischer_1980.csv).
FISCHER_1980 = ((28.0, 1.11), (42.0, 1.62), (70.0, 2.47), (125.0, 4.01), (238.0, 7.24), (406.0, 12.2),
                (575.0, 17.3))
#: Tran-Son-Tay, Sutera & Rao, Biophys. J. 46, 65 (1984), Table I, young cells: γ̇ [1/s], ω [rad/s],
#: its SD over 30 cells; 35 cP medium (../shared/reference/tank_treading_tran_son_tay_1984.csv).
TRAN_SON_TAY_1984 = ((28.6, 6.22, 0.31), (42.9, 9.42, 0.57), (57.1, 12.7, 0.57), (114.3, 24.6, 1.07),
                     (171.4, 37.4, 1.45))
#: Each reference as f/γ̇ [rev per unit strain] against γ̇, with its medium and default shear rate.
TT_REFERENCES = {
    "fischer": {"name": "Fischer 1980", "viscosity_Pas": 0.023, "shear_rate": 70.0,
                "points": tuple((g, f / g) for g, f in FISCHER_1980)},
    "tran-son-tay": {"name": "Tran-Son-Tay 1984", "viscosity_Pas": 0.035, "shear_rate": 57.1,
                     "points": tuple((g, w / (2.0 * math.pi * g)) for g, w, _ in TRAN_SON_TAY_1984)},
}
#: Cytoplasm over medium viscosity of the tank-treading runs: the smallest the scene allows
#: (Fischer 10/23 = 0.43, Tran-Son-Tay 10/35 = 0.29).
TT_VISCOSITY_RATIO = 0.5
TT_TOLERANCE = 0.30


def reference_f_over_shear_rate(reference: str, shear_rate: float) -> float:
    """f_TT/γ̇ [rev per unit strain] of a reference at γ̇ [1/s], linear in γ̇ between its points (its end
    values outside them)."""
    g, r = np.array(TT_REFERENCES[reference]["points"]).T
    return float(np.interp(shear_rate, g, r))


def _check_new_file(key: str, path: str):
    """An output file the case writes at its end: new, in an existing directory (checked before any work)."""
    if path:
        check_output_path(key, path, new=True)


def _reference(reference: str) -> dict:
    if reference not in TT_REFERENCES:
        raise InputError("--reference", reference, "one of " + ", ".join(TT_REFERENCES))
    return TT_REFERENCES[reference]


def _shear_run(case: str, device: str, quick: bool, *, shear_rate: float, capillary_number: float,
               viscosity_Pas: float, viscosity_ratio: float, strain: float, transient: float, steps: int,
               seed: int, trajectory: str = "") -> dict:
    """Build the shear scene with these values, run it and analyse the cell's motion.

    Returns a dict: ``motion`` (:class:`ShearMotion`), ``dynamics`` (:class:`ShearDynamics`) and
    ``info`` (JSON-ready numbers for the rows)."""
    from ..analysis.tank_treading import classify, shear_dynamics

    if not shear_rate > 0.0:
        raise InputError("--shear-rate", shear_rate, "a shear rate > 0 [1/s]")
    if not capillary_number >= 0.0:
        raise InputError("--capillary-number", capillary_number, ">= 0 (0: the Table I shear modulus)")
    if not steps >= 0:
        raise InputError("--steps", steps, "a value >= 0 (0: the default)")
    if not strain > 0.0 or not transient >= 0.0:
        raise InputError("--strain" if not strain > 0.0 else "--transient", strain if not strain > 0.0 else transient,
                         "strain > 0 and transient >= 0 [units of γ̇t]")
    _check_new_file("--trajectory", trajectory)
    box = list(QUICK_SHEAR_BOX_UM) if quick else list(SHEAR_SCENE["geometry"]["box_um"])
    d = {k: dict(v) for k, v in SHEAR_SCENE.items()}
    d["geometry"]["box_um"] = box
    d["cells"].update(center_um=[0.5 * b for b in box], viscosity_ratio=float(viscosity_ratio))
    d["fluid"]["viscosity_Pas"] = float(viscosity_Pas)
    d["flow"].update(shear_rate_per_s=float(shear_rate), capillary_number=float(capillary_number))
    d.update(run={"steps": 1, "seed": int(seed)}, source=case)
    scene = scene_from_dict(d)
    t0 = time.perf_counter()
    model, state, walls, meta = build(scene, device)
    cells, params, units = meta["cells"], meta["params"], meta["units"]
    sim = Simulation(model, state, params, device=device, seed=scene.run.seed, cells=cells, walls=walls)
    build_seconds, t0 = time.perf_counter() - t0, time.perf_counter()
    dt_s = params.dt * units.time_s
    steps_per_strain = 1.0 / (shear_rate * dt_s)
    total = int(steps) or (QUICK_SHEAR_STEPS if quick else int(round((strain + transient) * steps_per_strain)))
    every = 20 if quick else max(20, int(round(FRAME_STRAIN * steps_per_strain / 20.0)) * 20)
    frames, frame_steps, area_dev, volume_dev = [cells.unwrapped_vertices(sim)[0]], [0], 0.0, 0.0
    while sim.step_count < total:
        sim.run(min(every, total - sim.step_count))
        frames.append(cells.unwrapped_vertices(sim)[0])
        frame_steps.append(sim.step_count)
        r = cells.report(sim)
        area_dev, volume_dev = max(area_dev, r["area_deviation"]), max(volume_dev, r["volume_deviation"])
    seconds = time.perf_counter() - t0
    vertices, frame_steps = np.array(frames), np.array(frame_steps)
    time_s = frame_steps * dt_s
    # the transient is left out; a run too short for it (quick) is analysed over its second half
    start = min(transient / shear_rate, time_s[(len(time_s) - 1) // 2])
    sd = shear_dynamics(vertices, cells.triangles, time_s)
    motion = classify(sd, start)
    physical = meta["cell_parameters"]
    ca = shear_rate * viscosity_Pas * math.sqrt(scene.cells.area_um2 / math.pi) * 1e-6 / (physical.shear_modulus * 1e-6)
    if trajectory:
        np.savez(trajectory, vertices=vertices.astype(np.float32), steps=frame_steps, triangles=cells.triangles,
                 dt_s=dt_s, shear_rate_per_s=shear_rate, capillary_number=ca, viscosity_ratio=viscosity_ratio,
                 viscosity_Pas=viscosity_Pas, flow_axis=0, gradient_axis=2)
    counters = cells.bounce.counters.numpy()
    report = walls.report(sim)
    info = dict(quick=quick, device=str(sim.device), steps=int(total), strain=total / steps_per_strain,
                window_start_strain=motion.window_start_s * shear_rate, steps_per_strain=steps_per_strain,
                frames=len(frames), shear_rate_per_s=shear_rate, capillary_number=ca,
                shear_modulus_uN_m=physical.shear_modulus, viscosity_Pas=viscosity_Pas,
                viscosity_ratio=viscosity_ratio, particles=model.particle_count, box_um=box,
                area_deviation_max=area_dev, volume_deviation_max=volume_dev, bounces=int(counters[0]),
                bounce_fallbacks=int(counters[1]), particles_inside_walls=report["inside_now"],
                build_seconds=round(build_seconds, 1), seconds=round(seconds, 1),
                steps_per_s=round(total / seconds, 1),
                **{f"motion_{k}": v for k, v in motion.as_dict().items()})
    return {"motion": motion, "dynamics": sd, "info": info}


def _json(value: float) -> float | None:
    """A float for a row's extras, None when not finite (JSON has no NaN)."""
    return float(value) if math.isfinite(value) else None


def _intact_row(case: str, run: dict) -> Row:
    """The membrane stayed whole: the worst relative area or volume deviation of the frames within 1 %."""
    info = run["info"]
    return check(case, "area_volume_deviation_max", max(info["area_deviation_max"], info["volume_deviation_max"]),
                 0.0, "", 0.01, **info)


def _mode_row(case: str, mode: str, run: dict) -> Row:
    """1 when the run's mode is ``mode``."""
    m = run["motion"]
    return Row(case, f"mode_is_{mode}", float(m.mode == mode), 1.0, "", 0.0, m.mode == mode, dict(run["info"]))


@register("shear-tumbling")
def shear_tumbling(device: str, quick: bool, shear_rate: float = 200.0, capillary_number: float = 0.01,
                   strain: float = 42.0, transient: float = 1.0, steps: int = 0, seed: int = 1,
                   trajectory: str = "") -> list[Row]:
    """A stiff cell (Ca = 0.01, C = 1) in simple shear tumbles, at Jeffery's frequency within 20 %.
    Options: ``shear_rate`` γ̇ [1/s], ``capillary_number`` Ca (sets µ), ``strain`` analysed and
    ``transient`` left out [units of γ̇t], ``steps`` (overrides both), ``seed``, ``trajectory`` (.npz)."""
    run = _shear_run("shear-tumbling", device, quick, shear_rate=shear_rate, capillary_number=capillary_number,
                     viscosity_Pas=1.0e-3, viscosity_ratio=1.0, strain=strain, transient=transient, steps=steps,
                     seed=seed, trajectory=trajectory)
    from ..analysis.tank_treading import jeffery_tumbling_frequency_over_shear_rate

    m = run["motion"]
    return [
        _intact_row("shear-tumbling", run),
        _mode_row("shear-tumbling", "TU", run),
        check("shear-tumbling", "tumbling_frequency_over_shear_rate", m.tumbling_frequency_hz / shear_rate,
              jeffery_tumbling_frequency_over_shear_rate(m.orbit_aspect_ratio), "rev/strain", 0.20, relative=True,
              reference="Jeffery 1922, the spheroid of the cell's orbit (axis ratio motion_orbit_aspect_ratio)",
              jeffery_with_shape_aspect_ratio=jeffery_tumbling_frequency_over_shear_rate(m.aspect_ratio),
              standard_error=_json(m.tumbling_frequency_error_hz / shear_rate), **run["info"]),
    ]


@register("shear-tank-treading")
def shear_tank_treading(device: str, quick: bool, reference: str = "fischer", shear_rate: float = 0.0,
                        strain: float = 26.0, transient: float = 4.0, steps: int = 0, seed: int = 1,
                        trajectory: str = "") -> list[Row]:
    """A cell in a viscous medium (Ca = 2.2, C = 0.5) tank-treads, f/γ̇ as Fischer 1980 and Tran-Son-Tay
    1984 within 30 %. Options: ``reference`` (``fischer``: 23 mPa·s at 70 s⁻¹; ``tran-son-tay``: 35 mPa·s at
    57.1 s⁻¹), ``shear_rate`` γ̇ [1/s] (0: the reference's), ``strain``, ``transient``, ``steps``,
    ``seed``, ``trajectory`` as for shear-tumbling."""
    ref = _reference(reference)
    shear_rate = float(shear_rate) or ref["shear_rate"]
    run = _shear_run("shear-tank-treading", device, quick, shear_rate=shear_rate, capillary_number=0.0,
                     viscosity_Pas=ref["viscosity_Pas"], viscosity_ratio=TT_VISCOSITY_RATIO, strain=strain,
                     transient=transient, steps=steps, seed=seed, trajectory=trajectory)
    m = run["motion"]
    rows = [_intact_row("shear-tank-treading", run), _mode_row("shear-tank-treading", "TT", run)]
    for key in ("fischer", "tran-son-tay"):
        other = TT_REFERENCES[key]
        rows.append(check("shear-tank-treading", f"tt_frequency_over_shear_rate_vs_{key.replace('-', '_')}",
                          m.tank_treading_frequency_hz / shear_rate, reference_f_over_shear_rate(key, shear_rate),
                          "rev/strain", TT_TOLERANCE, relative=True, reference=other["name"],
                          reference_medium_Pas=other["viscosity_Pas"],
                          standard_error=_json(m.tank_treading_frequency_error_hz / shear_rate), **run["info"]))
    return rows


def _shear_rates(value, default) -> list[float]:
    """``--shear-rates``: a number, a list, or numbers separated by ';' or spaces (None: ``default``)."""
    if value is None:
        return list(default)
    try:
        if isinstance(value, str):
            rates = [float(v) for v in value.replace(";", " ").replace(",", " ").split()]
        else:
            rates = [float(v) for v in (value if isinstance(value, list) else [value])]
    except (TypeError, ValueError):
        rates = []
    if not rates or not all(r > 0.0 for r in rates):
        raise InputError("--shear-rates", value, "shear rates > 0 [1/s], e.g. \"28;70\"")
    return rates


@register("shear-sweep")
def shear_sweep(device: str, quick: bool, reference: str = "fischer", shear_rates=None, strain: float = 17.0,
                transient: float = 3.0, steps: int = 0, seed: int = 1, png: str = "shear_sweep.png") -> list[Row]:
    """Tank-treading frequency against shear rate in Fischer's (or Tran-Son-Tay's) medium, against their
    data within 30 %, and a PNG. Options: ``reference`` (medium and default shear rates, as for
    shear-tank-treading),
    ``shear_rates`` (e.g. "28;70"; quick default: the first two), ``strain``, ``transient``, ``steps``
    per point, ``seed``, ``png`` (the plot; "" for none)."""
    ref = _reference(reference)
    rates = _shear_rates(shear_rates, [g for g, _ in ref["points"]][:2 if quick else None])
    _check_new_file("--png", png)
    key = reference.replace("-", "_")
    rows, measured = [], []
    for g in rates:
        run = _shear_run("shear-sweep", device, quick, shear_rate=g, capillary_number=0.0,
                         viscosity_Pas=ref["viscosity_Pas"], viscosity_ratio=TT_VISCOSITY_RATIO, strain=strain,
                         transient=transient, steps=steps, seed=seed)
        m = run["motion"]
        ratio, err = m.tank_treading_frequency_hz / g, m.tank_treading_frequency_error_hz / g
        measured.append((g, m.tank_treading_frequency_hz, m.tank_treading_frequency_error_hz, m.mode))
        row = check("shear-sweep", f"tt_frequency_over_shear_rate_at_{g:g}_per_s_vs_{key}", ratio,
                    reference_f_over_shear_rate(reference, g), "rev/strain", TT_TOLERANCE, relative=True,
                    reference=ref["name"], standard_error=_json(err), **run["info"])
        # a frequency counts only from a tank-treading cell whose membrane stayed whole
        row.passed = row.passed and m.mode == "TT" and _intact_row("shear-sweep", run).passed
        rows.append(row)
    g, f = np.array([(r[0], r[1]) for r in measured]).T
    ref_g, ref_ratio = np.array(ref["points"]).T
    slope = float(np.sum(g * f) / np.sum(g * g))  # least squares through the origin
    ref_slope = float(np.sum(ref_g**2 * ref_ratio) / np.sum(ref_g**2))
    rows.append(check("shear-sweep", f"tt_frequency_slope_vs_{key}", slope, ref_slope, "rev/strain", TT_TOLERANCE,
                      relative=True, reference=ref["name"], shear_rates_per_s=rates,
                      modes=[r[3] for r in measured], quick=quick))
    if png:
        _plot_sweep(png, measured, quick)
        for r in rows:
            r.extra["png"] = png
    return rows


def _plot_sweep(path: str, measured, quick: bool):
    """f_TT/γ̇ against γ̇: the runs (error bars: block standard errors; a point whose mode is not TT
    is labelled with it) and both references."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6, 4))
    for key, marker in (("fischer", "s"), ("tran-son-tay", "^")):
        ref = TT_REFERENCES[key]
        g, r = np.array(ref["points"]).T
        ax.plot(g, r, marker, mfc="none", label=f"{ref['name']} ({1e3 * ref['viscosity_Pas']:g} mPa·s)")
    g, f, e = (np.array([m[i] for m in measured], float) for i in range(3))
    ax.errorbar(g, f / g, yerr=e / g, fmt="o", color="k", capsize=3,
                label="warpdld" + (" (quick: not resolved)" if quick else ""))
    for gi, ri, mode in zip(g, f / g, (m[3] for m in measured)):
        if mode != "TT":  # a frequency that does not come from a tank-treading cell
            ax.annotate(mode, (gi, ri), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set(xscale="log", xlabel="shear rate γ̇ [1/s]", ylabel="f_TT / γ̇ [rev per unit strain]",
           title="tank-treading frequency in simple shear")
    ax.set_xticks([20, 50, 100, 200, 500], labels=["20", "50", "100", "200", "500"])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
