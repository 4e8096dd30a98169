"""Wall validation cases: ``poiseuille`` (plates) and ``stream-width`` (the DLD cell).

Both start from the builder's equilibrated particles; τ₁ = h²ρ/(π²η) is the decay time of the slowest
plate mode. Statistics: the averaging window is split into four blocks; the standard error of the
block values is reported beside each checked quantity.

``poiseuille``: body-force-driven flow between plates at z = 0 and h, from rest; after max(10 τ₁, 6 τ)
(the flow develops and the fresh packing ages to its steady viscosity) the profile u(z) averaged over
60 τ₁ (quick: 150 τ₁, which brings the block standard error of η to ~1-3 %) is fitted with
u = A z(h − z) + u_s: η_fit = n f/(2A) against the input η (5%),
the slip u_s against u_max (2%), the number density of every 0.5 µm bin (the particle spacing) within
one cutoff of a wall against the bulk (5%), and no particle may be inside a wall at the end. Full: 10 µm
cube, n = 9 µm⁻³, r_c = 1 µm. Quick (CPU, ~3.5 min): a 5 µm cube at n = 9 µm⁻³, r_c = 1 µm (in a 4 µm
cube, h/r_c = 4, the layers where the wall forces act make up half the channel and η_fit reads 1.10 η
with the walls' pressure matched); tolerances 10% on η and 5% on the slip (block standard errors 2-6%),
20% on the bin densities (a 5 × 5 × 0.5 µm bin holds 112 particles of a packing that barely
rearranges: Poisson scatter 9%).

``stream-width --row-shift X``: the flow-only DLD cell (λ = 35, D = 25, G = 10, h = 10 µm, Δλ = X) at
n = 9 µm⁻³, r_c = 1 µm (the production cutoff), started from the plate profile, 10 + 60 τ₁. 2β from the
height-integrated flux
through the gap on the plane x = λ/2 (velocity interpolated at 50 × 20 points from the particles within
n^(-1/3)) against the paper's 3.03 µm (Δλ = 2.4) and 3.74 µm (Δλ = 3.6) within 0.15 µm, with Inglis'
parabolic estimate beside it. Quick (CPU, ~2.5 min): the cell scaled by ``QUICK_SCALE`` = 0.4 (G = 4 µm,
Δλ scaled, so ε is the same), 4 + 30 τ₁; 2β/G against the paper's ratio within 0.06 (G/r_c = 4 instead
of 10: the near-wall layers of one cutoff cover half the gap). ``--steps N`` sets the total (¼ develops).

``--h5 FILE`` writes the averaged fields (``/fields/flow_field``, ``/fields/gap_profile``) and the wall
meshes for ``tools/plot_flow.py``.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..analysis.flow import GridField, first_stream_width, flow_summary, gap_profile, inglis_critical_diameter
from ..builder import build
from ..errors import InputError
from ..io.paths import check_output_path
from ..scene import scene_from_dict, scene_to_dict
from ..walls import FlowSampler, WallSettings
from . import Row, check, register

#: Flow time [τ] after which a fresh packing has aged to the steady viscosity that
#: ``fluid.VISCOSITY_CALIBRATION`` refers to (plate channels and reverse Poiseuille, docs/fluid.md).
AGING_TAU = 6.0
#: Linear scale of the quick DLD cell: G = 4 µm = 4 r_c at the production cutoff (at 0.3, G/r_c = 3, the
#: near-wall layers of one cutoff filled 2/3 of the gap and 2β/G came out 20 % low).
QUICK_SCALE = 0.4
PAPER_TWO_BETA_UM = {2.4: 3.03, 3.6: 3.74}  # Chien et al. III.C, λ = 35 µm, G = 10 µm
_BLOCKS = 4


def _check_h5(path: str):
    if path:  # before the case runs, not when it writes at its end
        check_output_path("--h5", path, new=True)


def _scene(geometry: dict, fluid: dict, flow: dict, seed: int):
    return scene_from_dict({"geometry": geometry, "fluid": fluid, "flow": flow,
                            "run": {"steps": 1, "seed": seed}, "cells": {"count": 0},
                            "output": {"flow_grid_um": 0.25, "fields": ["stats", "flow_field"]}})


def _settings(scene, **overrides):
    """The builder's default wall settings with the fields given (not None) replaced; None if none is."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if not given:
        return None
    if not 0.0 <= given.get("shear_gain", 0.0) <= 1.0:
        raise InputError("--shear-gain", given["shear_gain"], "a gain between 0 and 1")
    lengths = scene.geometry.box_um if scene.geometry.kind == "plates" else None
    base = WallSettings(patch_um=max(lengths)) if lengths else WallSettings()
    return dataclasses.replace(base, **given)


def _option(value, unset):
    """A case option's value, or None when it holds its 'default' marker."""
    return None if value == unset else value


def _switch(key: str, value: int):
    """An on/off case option: 1 on, 0 off, −1 the default (None)."""
    if value not in (-1, 0, 1):
        raise InputError(key, value, "1 (on), 0 (off) or -1 (the default)")
    return None if value < 0 else bool(value)


def _run(scene, device, develop_steps: int, average_steps: int, grids, initial_flow: bool,
         gap: bool = False, settings: WallSettings | None = None):
    """Build and run: ``develop_steps`` steps, then ``average_steps`` while the samplers average, in
    _BLOCKS blocks. grids: {name: (lower, bin, dims)}, plus ``gap`` (Walls.gap_sampler) if asked.
    Returns (sim, walls, meta, samplers, {name: [raw per block]}, seconds)."""
    from ..simulation import Simulation

    model, state, walls, meta = build(scene, device, initial_flow=initial_flow, settings=settings)
    sim = Simulation(model, state, meta["params"], device=device, seed=scene.run.seed, walls=walls)
    interval = walls.settings.sample_interval
    samplers = {k: FlowSampler(walls, lo, b, d, interval, start_step=develop_steps) for k, (lo, b, d) in grids.items()}
    if gap:
        samplers["gap"] = walls.gap_sampler(interval, develop_steps)
    for k, one in samplers.items():
        sim.add_sampler(k, one)
    t0 = time.perf_counter()
    sim.run(develop_steps)
    blocks = {k: [] for k in samplers}
    previous = {k: s.raw() for k, s in samplers.items()}
    for _ in range(_BLOCKS):
        sim.run(average_steps // _BLOCKS)
        for k, s in samplers.items():
            now = s.raw()
            blocks[k].append((now[0] - previous[k][0], now[1] - previous[k][1]))
            previous[k] = now
    return sim, walls, meta, samplers, blocks, time.perf_counter() - t0


def _combined(raws):
    return sum(r[0] for r in raws), sum(r[1] for r in raws)


def _standard_error(values) -> float:
    v = np.asarray(values, float)
    return float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan")


def _write_h5(path: str, scene, meta, step: int, fields: dict[str, tuple[GridField, bool]], summary: dict):
    """fields: {name: (field, interpolated)}; binned fields carry density_per_um3, interpolated ones the
    mean interpolation weight."""
    from ..io.h5 import H5Writer

    units = meta["units"]
    v_um_s = units.velocity_m_s * 1e6
    with H5Writer(path, scene_to_dict(scene), units.as_dict(), {k: v for k, v in summary.items()
                                                                 if isinstance(v, (int, float))}) as w:
        for name, (f, interpolated) in fields.items():
            extra = {"weight": f.count.astype(np.float32)} if interpolated else {
                "density_per_um3": f.density.astype(np.float32)}
            w.append(f"fields/{name}", step, units={"velocity_um_s": "µm/s", "density_per_um3": "µm⁻³",
                                                    "origin_um": "µm", "bin_um": "µm"},
                     velocity_um_s=(f.velocity * v_um_s).astype(np.float32), origin_um=f.origin_um,
                     bin_um=f.bin_um, samples=np.int64(f.samples), **extra)
        for name, mesh in meta["meshes"].items():
            w.write_static(f"walls/{name}", vertices_um=np.asarray(mesh.vertices, np.float32),
                           triangles=np.asarray(mesh.faces, np.int32))


def _poiseuille_fit(f: GridField, h: float, force: float, number_density: float):
    """(η_fit, u_max, slip) of u = A z(h − z) + u_s through the bins of a z-profile grid."""
    z = f.centres(2)
    u = f.velocity[0, 0, :, 0]
    w = f.count[0, 0, :]
    basis = np.stack([z * (h - z), np.ones_like(z)], axis=1)
    sw = np.sqrt(w)
    (a, slip), *_ = np.linalg.lstsq(basis * sw[:, None], u * sw, rcond=None)
    return number_density * force / (2.0 * a), a * h * h / 4.0 + slip, slip


def _channel_schedule(scene, lengths, quick: bool, steps: int):
    """(develop, average, grids) of a plate-channel case: develop the flow (10 τ₁, τ₁ = h²ρ/(π²η) the
    slowest mode) and the fresh packing's aging to its steady viscosity (~5 τ, fluid.py), then average
    150 τ₁ (quick) or 60 τ₁; ``steps`` > 0: that total, 1/7 developing. The grid is the z profile in
    0.25 µm bins."""
    from ..builder import fluid_parameters

    params = fluid_parameters(scene)[0]
    h = lengths[2]
    tau1 = h * h * params.mass * params.number_density / (math.pi**2 * params.eta) / params.dt
    develop, average = int(max(10 * tau1, AGING_TAU / params.dt)), int((150 if quick else 60) * tau1)
    if steps:
        develop, average = steps // 7, steps - steps // 7
    bin_z = 0.25
    grid = {"profile": ((0.0, 0.0, 0.0), (lengths[0], lengths[1], bin_z), (1, 1, int(round(h / bin_z))))}
    return develop, average, grid


@register("poiseuille")
def case_poiseuille(device: str, quick: bool, seed: int = 1, h5: str = "", number_density: float = 0.0,
                    cutoff: float = 0.0, length: float = 0.0, shear_gain: float = -1.0, steps: int = 0,
                    density_gain: float = 0.0, density_layers: int = 0,
                    match_wall_pressure: int = -1) -> list[Row]:
    """Body-force Poiseuille flow between frozen-particle plates: η, slip, near-wall density and no
    particle inside a wall, against the analytic profile.

    Options: ``number_density`` [µm⁻³], ``cutoff`` [µm], ``length`` (cube edge [µm]) override the
    sizes of the quick/full versions (0: theirs); ``shear_gain`` the adaptive shear gain (< 0: default);
    ``steps`` the total (1/7 develops); ``density_gain``, ``density_layers`` the adaptive density force
    (0: the defaults); ``match_wall_pressure`` 1/0 turns the walls' pressure matching on/off (−1: default)."""
    _check_h5(h5)
    for key, value in (("--steps", steps), ("--density-gain", density_gain), ("--density-layers", density_layers)):
        if not value >= 0:
            raise InputError(key, value, "a value >= 0 (0: the default)")
    lengths = (length,) * 3 if length else ((5.0, 5.0, 5.0) if quick else (10.0, 10.0, 10.0))
    n = number_density or 9.0
    cutoff = cutoff or 1.0
    # the quick channel is 5 µm: its two wall layers of one cutoff are 40 % of the gap, and at the
    # default design (Re 0.25, Ma 0.008) it flows 1.116 × η (1.048 × at the old one) while the
    # wall-free quick box gives 1.0 (fluid.VISCOSITY_CALIBRATION); the full-size case keeps 5 %
    tol_eta, tol_slip, tol_density = (0.15, 0.05, 0.20) if quick else (0.05, 0.02, 0.05)
    scene = _scene({"kind": "plates", "box_um": list(lengths)},
                   {"number_density_per_um3": n, "cutoff_um": cutoff},
                   {"target_umax_um_s": 1000.0, "zero_lateral_flux": False}, seed)
    develop, average, grid = _channel_schedule(scene, lengths, quick, steps)
    h = lengths[2]
    settings = _settings(scene, shear_gain=_option(float(shear_gain), -1.0),
                         match_wall_pressure=_switch("--match-wall-pressure", match_wall_pressure),
                         density_gain=_option(float(density_gain), 0.0),
                         density_layers=_option(int(density_layers), 0))
    sim, walls, meta, samplers, blocks, seconds = _run(scene, device, develop, average, grid, initial_flow=False,
                                                       settings=settings)
    p, geometry = meta["params"], meta["geometry"]
    n_fluid = meta["fluid_count"] / geometry.fluid_volume_um3()
    fits = [_poiseuille_fit(samplers["profile"].field(raw=r), h, meta["body_force"], n_fluid)
            for r in blocks["profile"]]
    field = samplers["profile"].field(raw=_combined(blocks["profile"]))
    eta_fit, u_max, slip = _poiseuille_fit(field, h, meta["body_force"], n_fluid)
    # density on 0.5 µm bins (pairs of velocity bins): about the particle spacing, the finest scale a
    # number density means something at
    density = 0.5 * (field.density[0, 0, 0::2] + field.density[0, 0, 1::2]) / n_fluid
    z = 0.5 * (field.centres(2)[0::2] + field.centres(2)[1::2])
    near = (z < p.cutoff) | (z > h - p.cutoff)
    worst = float(density[near][np.argmax(np.abs(density[near] - 1.0))])
    inside = walls.count_inside(sim)
    report = walls.report(sim)
    # the bulk alone (farther than one cutoff from both walls, where no adaptive force acts): its
    # curvature is the fluid's own viscosity, its extrapolation to z = 0, h the slip of the bulk flow
    zc, uc = field.centres(2), field.velocity[0, 0, :, 0]
    bulk = (zc > p.cutoff) & (zc < h - p.cutoff)
    a_bulk, s_bulk = np.polyfit(zc[bulk] * (h - zc[bulk]), uc[bulk], 1)
    extra = {"device": str(sim.device), "quick": quick, "cutoff_um": p.cutoff,
             "viscosity_calibration": p.viscosity_calibration, "shear_gain": walls.settings.shear_gain,
             "steps": develop + average, "seconds": round(seconds, 1),
             "particles": meta["fluid_count"] + meta["wall_count"],
             "eta_bulk_fit_over_input": n_fluid * meta["body_force"] / (2.0 * a_bulk) / p.eta,
             "slip_bulk_fit_over_umax": s_bulk / u_max,
             "u_over_umax": [round(float(v), 4) for v in uc / u_max],
             "slip_blocks_over_umax": [round(float(f[2] / f[1]), 4) for f in fits],
             "eta_blocks_over_input": [round(float(f[0] / p.eta), 4) for f in fits],
             "density_gain": walls.settings.density_gain, "density_layers": walls.settings.density_layers,
             "match_wall_pressure": walls.settings.match_wall_pressure,
             "list_builds": report["list_builds"]}
    if h5:
        _write_h5(h5, scene, meta, sim.step_count, {"flow_field": (field, False)},
                  {"eta_fit": eta_fit, "u_max": u_max, "slip": slip})
    return [
        check("poiseuille", "eta_fit_over_input", eta_fit / p.eta, 1.0, "", tol_eta,
              standard_error=_standard_error([f[0] / p.eta for f in fits]), **extra),
        check("poiseuille", "slip_over_umax", slip / u_max, 0.0, "", tol_slip,
              standard_error=_standard_error([f[2] / f[1] for f in fits]),
              u_max_um_s=u_max * meta["units"].velocity_m_s * 1e6, **extra),
        check("poiseuille", "near_wall_density_over_bulk", worst, 1.0, "", tol_density,
              profile=[round(float(v), 3) for v in density], **extra),
        Row("poiseuille", "particles_inside_walls", float(inside), 0.0, "", 0.0, inside == 0,
            {"reflections": report["reflections"], "reflection_fallbacks": report["reflection_fallbacks"], **extra}),
    ]


@register("couette")
def case_couette(device: str, quick: bool, seed: int = 1, h5: str = "", shear_rate: float = 200.0,
                 steps: int = 0) -> list[Row]:
    """Plane Couette flow between moving plates (the ``shear`` drive): the plates at ∓γ̇h/2 along x,
    no body force. Checks the bulk shear rate against γ̇ (a line fitted farther than one cutoff
    from both plates), the slip of that line at the plates, the worst deviation of any bin (the
    near-wall ones included) from the ideal line, and that no particle ends inside a plate.
    Options: ``shear_rate`` γ̇ [1/s] (default 200: plate speed 500 µm/s quick, 1000 µm/s full, like the
    Poiseuille case's u_max), ``steps`` the total (1/7 develops)."""
    _check_h5(h5)
    if not shear_rate > 0.0:
        raise InputError("--shear-rate", shear_rate, "a shear rate > 0 [1/s]")
    if not steps >= 0:
        raise InputError("--steps", steps, "a value >= 0 (0: the default)")
    lengths = (5.0, 5.0, 5.0) if quick else (10.0, 10.0, 10.0)
    tol_rate, tol_slip, tol_profile = (0.10, 0.05, 0.10) if quick else (0.05, 0.02, 0.05)
    scene = _scene({"kind": "plates", "box_um": list(lengths)}, {},
                   {"drive": "shear", "shear_rate_per_s": float(shear_rate), "zero_lateral_flux": False}, seed)
    develop, average, grid = _channel_schedule(scene, lengths, quick, steps)
    h = lengths[2]
    sim, walls, meta, samplers, blocks, seconds = _run(scene, device, develop, average, grid, initial_flow=False)
    p, speed = meta["params"], meta["plate_speed"]

    def fit(field):
        z, u = field.centres(2), field.velocity[0, 0, :, 0]
        bulk = (z > p.cutoff) & (z < h - p.cutoff)
        slope, intercept = np.polyfit(z[bulk] - 0.5 * h, u[bulk], 1)
        return slope, intercept, z, u

    rates = [fit(samplers["profile"].field(raw=r))[0] * h / (2.0 * speed) for r in blocks["profile"]]
    slope, intercept, z, u = fit(samplers["profile"].field(raw=_combined(blocks["profile"])))
    ideal = speed * (2.0 * z / h - 1.0)
    slip = 0.5 * ((speed - (slope * 0.5 * h + intercept)) + ((-slope * 0.5 * h + intercept) + speed)) / speed
    worst = float(np.max(np.abs(u - ideal)) / speed)
    report = walls.report(sim)
    extra = {"device": str(sim.device), "quick": quick, "shear_rate_per_s": float(shear_rate),
             "plate_speed_um_s": speed * meta["units"].velocity_m_s * 1e6, "steps": develop + average,
             "seconds": round(seconds, 1), "particles": meta["fluid_count"] + meta["wall_count"],
             "u_over_plate_speed": [round(float(v), 4) for v in u / speed],
             "rate_blocks_over_input": [round(float(r), 4) for r in rates],
             "list_builds": report["list_builds"]}
    if h5:
        field = samplers["profile"].field(raw=_combined(blocks["profile"]))
        _write_h5(h5, scene, meta, sim.step_count, {"flow_field": (field, False)},
                  {"shear_rate_over_input": slope * h / (2.0 * speed), "slip": slip})
    inside = walls.count_inside(sim)
    return [
        check("couette", "bulk_shear_rate_over_input", slope * h / (2.0 * speed), 1.0, "", tol_rate,
              standard_error=_standard_error(rates), **extra),
        check("couette", "slip_over_plate_speed", slip, 0.0, "", tol_slip, **extra),
        check("couette", "worst_bin_deviation_over_plate_speed", worst, 0.0, "", tol_profile, **extra),
        Row("couette", "particles_inside_walls", float(inside), 0.0, "", 0.0, inside == 0,
            {"reflections": report["reflections"], "reflection_fallbacks": report["reflection_fallbacks"], **extra}),
    ]


@register("stream-width")
def case_stream_width(device: str, quick: bool, row_shift: float = 2.4, seed: int = 1, steps: int = 0,
                      h5: str = "", cutoff: float = 0.0, shear_gain: float = -1.0,
                      match_wall_pressure: int = -1, scale: float = 0.0) -> list[Row]:
    """2β at row shift ``row_shift`` [µm] (of the full-size cell); ``steps`` overrides the total,
    ``cutoff`` [µm] the kernel cutoff (default 1, the production value), ``shear_gain`` the adaptive shear
    gain (< 0: default), ``match_wall_pressure`` as for ``poiseuille``, ``scale`` the cell's linear scale
    (0: ``QUICK_SCALE`` quick, 1 full)."""
    if not 0.0 < row_shift < 35.0:
        raise InputError("--row-shift", row_shift, "0 < Δλ < λ = 35 µm")
    _check_h5(h5)
    if not 0.0 <= scale <= 1.0:
        raise InputError("--scale", scale, "a linear scale of the cell in (0, 1] (0: the default)")
    scale = scale or (QUICK_SCALE if quick else 1.0)
    lam, diameter, h = 35.0 * scale, 25.0 * scale, 10.0 * scale
    n, rc = 9.0, 1.0
    if cutoff:
        if not 0.5 <= cutoff <= 3.0:
            raise InputError("--cutoff", cutoff, "a kernel cutoff between 0.5 and 3 µm")
        rc = float(cutoff)
    scene = _scene({"kind": "dld", "spacing_um": lam, "post_diameter_um": diameter, "height_um": h,
                    "row_shift_um": row_shift * scale},
                   {"number_density_per_um3": n, "cutoff_um": rc},
                   {"target_umax_um_s": 1000.0, "zero_lateral_flux": True}, seed)
    from ..builder import fluid_parameters

    params = fluid_parameters(scene)[0]
    tau1 = h * h * params.mass * n / (math.pi**2 * params.eta) / params.dt
    develop, average = (int(4 * tau1), int(30 * tau1)) if quick else (int(10 * tau1), int(60 * tau1))
    if steps:
        develop, average = steps // 4, steps - steps // 4
    gap = lam - diameter
    cell_bin = 0.5 * scale
    grids = {"cell": ((0.0, 0.0, 0.0), (cell_bin, cell_bin, h / 10.0),
                      (int(round(lam / cell_bin)), int(round(lam / cell_bin)), 10))}
    sim, walls, meta, samplers, blocks, seconds = _run(scene, device, develop, average, grids, initial_flow=True,
                                                       gap=True, settings=_settings(
                                                           scene, shear_gain=_option(float(shear_gain), -1.0),
                                                           match_wall_pressure=_switch("--match-wall-pressure",
                                                                                       match_wall_pressure)))
    p, geometry, units = meta["params"], meta["geometry"], meta["units"]
    fraction = row_shift / 35.0
    two_beta_blocks = []
    for r in blocks["gap"]:
        prof = gap_profile(samplers["gap"].field(raw=r))
        two_beta_blocks.append(2.0 * first_stream_width(prof.edges_um, prof.flux * np.diff(prof.edges_um), fraction))
    gap_field = samplers["gap"].field(raw=_combined(blocks["gap"]))
    cell_field = samplers["cell"].field(raw=_combined(blocks["cell"]))
    profile = gap_profile(gap_field)
    summary = flow_summary(cell_field, geometry.fluid_volume_um3(), lam, mass=p.mass, number_density=n,
                           viscosity=p.eta, sound_speed=p.sound_speed, gap_um=gap, gap=profile,
                           row_shift_um=row_shift * scale)
    v_um_s = units.velocity_m_s * 1e6
    report = walls.report(sim)
    inglis = inglis_critical_diameter(gap, fraction)
    extra = {"device": str(sim.device), "quick": quick, "scale": scale, "row_shift_um": row_shift, "cutoff_um": rc,
             "viscosity_calibration": p.viscosity_calibration, "shear_gain": walls.settings.shear_gain,
             "match_wall_pressure": walls.settings.match_wall_pressure,
             "two_beta_blocks_um": [round(v / scale, 4) for v in two_beta_blocks], "steps": develop + average,
             "seconds": round(seconds, 1), "particles": meta["fluid_count"] + meta["wall_count"],
             "inglis_two_beta_um": inglis / scale, "beta_um": summary["beta_um"] / scale,
             "u_max_um_s": summary["u_max"] * v_um_s, "U_ave_um_s": summary["U_ave"] * v_um_s,
             "Re": summary["Re"], "Ma": summary["Ma"], "flow_angle_deg": summary["flow_angle_deg"],
             "standard_error_two_beta_um": _standard_error(two_beta_blocks) / scale,
             "particles_inside_walls": report["inside_now"], "reflections": report["reflections"],
             "reflection_fallbacks": report["reflection_fallbacks"], "list_builds": report["list_builds"],
             "lateral_force_over_axial": report["lateral_force"][0] / meta["body_force"]}
    if h5:
        _write_h5(h5, scene, meta, sim.step_count, {"flow_field": (cell_field, False),
                                                    "gap_profile": (gap_field, True)}, summary)
    expected = PAPER_TWO_BETA_UM.get(round(row_shift, 6))
    if expected is None:  # no paper value: Inglis' estimate is the reference, reported as unchecked
        return [Row("stream-width", "two_beta_um", summary["two_beta_um"] / scale, inglis / scale, "µm",
                    float("nan"), True, {"reference": "inglis", **extra})]
    if quick:
        return [check("stream-width", "two_beta_over_gap", summary["two_beta_um"] / gap, expected / 10.0, "",
                      0.06, two_beta_um_full_scale=summary["two_beta_um"] / scale, **extra)]
    return [check("stream-width", "two_beta_um", summary["two_beta_um"], expected, "µm", 0.15, **extra)]
