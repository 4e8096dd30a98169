"""Scene → Model, State, Walls → Simulation: the fluid, the frozen wall particles, the drive and the
cells of a scene, assembled into the one object a run talks to (:func:`build_simulation`).

Wall and fluid particles are cut from one tiling of an equilibrated periodic SDPD block of the scene's
fluid parameters (a random packing relaxed by SDPD: the fluid's Schmidt number is so high that a lattice
start would stay a lattice), so the walls have the structure of the bulk fluid and the initial fluid is
already equilibrated next to them. The EOS reference is calibrated to the block's mean density, so that the
walls' pressure equals the bulk's (:func:`calibrated_parameters`). The block's box divides the cell exactly, including the DLD row shift: a
block of (Lx/kx, Ly/ky, Lz_b) with row shift Δλ/kx tiles the row-shifted cell without seams. A point
of the tiling with signed distance d becomes fluid for d ≥ 0 and a frozen WALL particle for
−t ≤ d < 0, t = the cutoff. Equilibrated blocks are cached in memory and on disk
(``$WARPDLD_CACHE`` or ``~/.cache/warpdld``), keyed by everything that shapes them.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .disk_cache import cached_arrays
from .errors import InputError
from .fluid import choose_parameters
from .geometry import SolidGeometry
from .kernels.particle_types import FLUID_OUTER, WALL
from .model import make_model, make_state
from .scene import MAX_STEPS
from .walls import Walls, WallSettings

#: Re and Ma a run starts below unless run.force (the paper: "Re < 0.3", "Ma < 0.01").
RE_LIMIT, MA_LIMIT = 0.3, 0.01
_BLOCK_TARGET_UM = 5.0  # block edge aimed at: > 2 (cutoff + skin), small enough to equilibrate fast
_BLOCK_STEPS = 1000  # steps of equilibration of a block: ~20 velocity relaxation times


def fluid_parameters(scene):
    """(SDPDParams, UnitSystem, report) for the scene's fluid at the flow's target speed, with the gap G
    (dld) or the plate distance as the length of Re."""
    f, g = scene.fluid, scene.geometry
    for key in ("eos_p0", "sim_viscosity"):
        if getattr(f, key):
            raise InputError(f"fluid.{key}", getattr(f, key), "0 (auto); the builder derives it from "
                             "mach_target and the Reynolds number")
    length = g.gap_um if g.kind == "dld" else g.box_um[2]
    params, units, report = choose_parameters(number_density=f.number_density_per_um3, eta_phys_Pas=f.viscosity_Pas,
                             temperature_K=f.temperature_K, u_target_um_s=scene.flow_speed_um_s,
                             length_scale_um=length, cutoff_um=f.cutoff_um, kernel=f.kernel,
                             alpha=f.eos_exponent, mach_target=f.mach_target,
                             bulk_viscosity_ratio=f.bulk_viscosity_ratio, spin=f.spin,
                             thermal_noise=f.thermal_noise)
    if f.eos_b:
        params = dataclasses.replace(params, b=float(f.eos_b))
    return params, units, report


def step_parameters(scene, params, units, report):
    """params with the cell's viscosity contrast (cytosol pairs C η, dt / s), the friction limit of the
    fluid next to the membrane (fluid and coupling friction rates added) and ``run.dt_s`` applied.

    ``run.dt_s`` > 0 sets dt, which must not exceed the one the chooser picked: the smallest of the
    stability limits (pair-friction Courant number and sound Courant number, ``report["dt_limits"]``;
    divided by the contrast's friction factor with a cell of C > 1 and ``cells.cytosol_mass = "solvent"``).
    ``report``'s dt and step counts
    follow (in place)."""
    if scene.cells.count and scene.cells.viscosity_ratio != 1.0:  # cytosol C η (dt / s unless "matched")
        params = params.with_viscosity_ratio(scene.cells.viscosity_ratio, scene.cells.cytosol_mass)
    if scene.cells.count:
        # the fluid next to a membrane feels the coupling's friction too: the explicit friction limit
        # binds their sum (measured: at the fluid's own limit the membrane heats to 14 k_BT in 60
        # steps; docs/fluid.md "Time step"), the cytosol's with what its friction exceeds λ by
        from .cells import scene_coupling_friction_rate

        params = params.with_added_friction(params.cytosol_friction_excess + scene_coupling_friction_rate(scene, params))
    if scene.run.dt_s > 0.0:
        limit_s = params.dt * units.time_s
        if scene.run.dt_s > limit_s * (1.0 + 1e-9):
            raise InputError("run.dt_s", scene.run.dt_s, f"0 (auto) or <= {limit_s:.4g} s, this scene's "
                             "stability limit (pair-friction and sound Courant numbers)")
        params = dataclasses.replace(params, dt=scene.run.dt_s / units.time_s)
    dt_s = params.dt * units.time_s
    if scene.run.time_s > MAX_STEPS * dt_s:
        raise InputError("run.time_s", scene.run.time_s, f"<= {MAX_STEPS * dt_s:.4g} s, {MAX_STEPS} steps of "
                         f"dt = {dt_s:.4g} s (the device's int32 step counter)")
    ratio = report["dt_s"] / (params.dt * units.time_s)  # 1 when dt is the chooser's
    report.update(dt_s=params.dt * units.time_s,
                  steps_per_viscous_time_G2_over_nu=report["steps_per_viscous_time_G2_over_nu"] * ratio,
                  steps_per_traversal_G_over_u=report["steps_per_traversal_G_over_u"] * ratio)
    return params


def estimate_body_force(geometry: SolidGeometry, params, u_max: float) -> tuple[float, float]:
    """(F_x [k_BT/µm per particle], expected mean u_x [µm/τ]) for a target u_max [µm/τ].

    Plates: plane Poiseuille, u_max = f n h²/(8η), mean 2/3 u_max. DLD: a Hele-Shaw estimate: the
    post array (solid fraction φ) passes (1 − φ)/(1 + φ) of the plate channel's flux (Maxwell-Garnett
    for impermeable cylinders), which goes through the gap G of the period λ, with a peak of 1.25 times
    the mean across the gap: u_max ≈ 1.25 · 1.5 · (λ/G) (1 − φ)/(1 + φ) · ⅔ u_plates. An estimate
    only: the run reports the u_max it gets.
    """
    lx, ly, h = geometry.cell_um
    per_force = params.number_density * h * h / (8.0 * params.eta)  # plate channel u_max per unit force
    if geometry.kind == "box":
        return 0.0, 0.0
    if geometry.kind == "plates":
        f = u_max / per_force
        return f, 2.0 / 3.0 * u_max
    phi = geometry.post_area_um2() / (lx * ly)
    _, y_post, y_next = geometry.gap_um()
    conduct = (1.0 - phi) / (1.0 + phi)
    gap_peak = 1.25 * 1.5 * (ly / (y_next - y_post)) * conduct * (2.0 / 3.0)
    f = u_max / (per_force * gap_peak)
    return f, conduct * (2.0 / 3.0) * f * per_force * (lx * ly * h) / geometry.fluid_volume_um3()


def drive_force(scene, geometry: SolidGeometry, params, units, report) -> tuple[float, float]:
    """(F_x [k_BT/µm per particle], expected mean u_x [µm/τ]) of the scene's drive: the estimate for
    flow.target_umax_um_s, or that scaled to an explicit flow.body_force_pN (0 for the shear drive).

    Raises:
        InputError: flow.body_force_pN whose flow (Stokes: u ∝ F) leaves Re < RE_LIMIT, Ma < MA_LIMIT of
            the design, or with run.force Ma < 1 (no weakly compressible fluid carries a supersonic
            flow; this also keeps the force finite in float32).
    """
    if scene.flow.drive == "shear":
        return 0.0, 0.0
    force, u_mean = estimate_body_force(geometry, params, scene.flow_speed_um_s * 1e-6 / units.velocity_m_s)
    requested = scene.flow.body_force_pN
    if requested > 0.0:
        design_pN = force * units.force_N * 1e12
        scale = requested / design_pN if force else 0.0
        force, u_mean = force * scale, u_mean * scale
        re, ma = report["reynolds"] * scale, report["mach"] * scale
        limit = 1.0 / report["mach"] if scene.run.force else min(RE_LIMIT / report["reynolds"],
                                                                     MA_LIMIT / report["mach"])
        if scale >= limit:
            rule = ("Ma < 1, a subsonic flow, even with run.force" if scene.run.force else
                    f"Re < {RE_LIMIT:g} and Ma < {MA_LIMIT:g}, or run.force = true")
            raise InputError("flow.body_force_pN", requested, f"< {limit * design_pN:.4g} pN ({rule}): it drives "
                             f"Re = {re:.3g}, Ma = {ma:.3g}")
    return force, u_mean


def check_scene(scene) -> None:
    """The build's checks that need the fluid chooser but no particles (the fluid parameters,
    run.dt_s, flow.body_force_pN): quick, so a run makes them before it writes anything."""
    params, units, report = fluid_parameters(scene)
    params = step_parameters(scene, params, units, report)
    drive_force(scene, SolidGeometry.from_scene(scene.geometry, wall_thickness_um=params.cutoff), params, units,
                report)


def _block_lengths(geometry: SolidGeometry, minimum: float):
    """Block box (lengths, shift) that tiles the cell exactly (row shift included)."""
    lx, ly, h = geometry.cell_um
    kx, ky = (max(1, int(L // _BLOCK_TARGET_UM)) for L in (lx, ly))
    lz = max(_BLOCK_TARGET_UM, minimum)
    lengths = (lx / kx, ly / ky, lz)
    if min(lengths) <= minimum:
        raise InputError("geometry.box_um", list(geometry.cell_um), f"periodic lengths > {minimum:g} µm "
                         "(2 × (cutoff + skin))")
    return lengths, geometry.row_shift_um / kx, (kx, ky)


def random_packing(lengths, shift: float, number_density: float, rng: np.random.Generator,
                   min_distance_ratio: float = 0.8) -> np.ndarray:
    """round(n V) positions [µm] in the row-shifted periodic box by random sequential addition with a
    minimum distance of ``min_distance_ratio`` n^(-1/3): amorphous, homogeneous and without overlaps
    (packing fraction 0.27 for the default, well below the 0.38 where addition jams)."""
    L = np.asarray(lengths, np.float64)
    count = int(round(number_density * np.prod(L)))
    r2 = (min_distance_ratio * number_density ** (-1.0 / 3.0)) ** 2
    x = np.empty((count, 3))
    placed = 0
    while placed < count:
        q = rng.uniform(0.0, 1.0, 3) * L
        d = x[:placed] - q
        k = np.round(d[:, 0] / L[0])
        d[:, 0] -= k * L[0]
        d[:, 1] -= k * shift
        d[:, 1:] -= np.round(d[:, 1:] / L[1:]) * L[1:]
        if placed == 0 or np.min(np.einsum("ij,ij->i", d, d)) >= r2:
            x[placed] = q
            placed += 1
    return x


def equilibrated_block(params, lengths, shift: float, seed: int, device):
    """(positions [µm] shape [n, 3], mean kernel density d̄ [µm⁻³]) of a periodic block of the fluid:
    a random packing relaxed by ``_BLOCK_STEPS`` steps of SDPD without flow, half of them with the EOS
    calibrated to the measured d̄ (:func:`calibrated_parameters`). Cached in memory and on disk."""
    from .simulation import Simulation

    key_data = {"params": dataclasses.asdict(params), "lengths": list(lengths), "shift": shift, "seed": seed,
                "steps": _BLOCK_STEPS, "version": 2}

    def relax_block():
        rng = np.random.default_rng(seed)
        x = random_packing(lengths, shift, params.number_density, rng)
        model = make_model(np.full(len(x), FLUID_OUTER, np.int32), params.mass, params.inertia, lengths, shift=shift,
                           device=device)
        state = make_state(x, rng.normal(0.0, math.sqrt(params.kT / params.mass), x.shape), np.zeros_like(x),
                           device=device)
        current = params
        for _ in range(2):
            sim = Simulation(model, state, current, device=device, seed=seed, cell_reorder=False)
            sim.run(_BLOCK_STEPS // 2)
            mean_density = float(np.mean(state.particle_density.numpy()))
            current = calibrated_parameters(params, mean_density)
        return {"x": state.particle_x.numpy().astype(np.float64), "mean_density": np.float64(mean_density)}

    block = cached_arrays("block", key_data, relax_block)
    return block["x"], float(block["mean_density"])


def calibrated_parameters(params, mean_density: float):
    """params with the EOS reference d0 set to the mean kernel density d̄ of the equilibrated fluid.

    Frozen wall particles carry d = d0 (``sdpd_density``): with d0 = d̄ their pressure equals the bulk
    fluid's, so the walls neither push the fluid away nor pull it in. (The walls also need the fluid's
    default b = p0, zero pressure at rest: with b = 0 the cold fluid sticks to and slips over the
    corrugation of the frozen wall; see docs/walls.md.)"""
    return dataclasses.replace(params, density_ref=float(mean_density))


def tile_block(block: np.ndarray, lengths, shift: float, tiles_xy, z_range) -> np.ndarray:
    """Copies of the block at (a L_x, b L_y + a s, c L_z) covering the cell in x, y and z_range [µm]."""
    lbx, lby, lbz = lengths
    kx, ky = tiles_xy
    z0, z1 = z_range
    cz = np.arange(int(math.floor(z0 / lbz)), int(math.ceil(z1 / lbz)))
    a, b, c = np.meshgrid(np.arange(kx), np.arange(ky), cz, indexing="ij")
    offsets = np.stack([a * lbx, b * lby + a * shift, c * lbz], -1).reshape(-1, 3)
    x = (offsets[:, None, :] + block[None, :, :]).reshape(-1, 3)
    return x[(x[:, 2] >= z0) & (x[:, 2] < z1)]


def wrap_host(x: np.ndarray, geometry: SolidGeometry) -> np.ndarray:
    """Positions wrapped into [0, Lx) × [0, Ly) with the row shift (host twin of wrap_position)."""
    lx, ly, _ = geometry.cell_um
    x = x.copy()
    n = np.floor(x[:, 0] / lx)
    x[:, 0] -= n * lx
    x[:, 1] -= n * geometry.row_shift_um
    x[:, 1] -= np.floor(x[:, 1] / ly) * ly
    if not geometry.has_plates:
        x[:, 2] -= np.floor(x[:, 2] / geometry.cell_um[2]) * geometry.cell_um[2]
    return x


def build(scene, device, *, seed: int | None = None, settings: WallSettings | None = None,
          initial_flow: bool = False, cells: bool = True):
    """The scene's particles, walls and drive on ``device``.

    Args:
        scene: a resolved :class:`warpdld.scene.Scene`; its cells (``[cells] count``) are appended by
            :func:`warpdld.cells.add_cells` (membrane vertices at the particle tail, inner fluid labelled).
        device: Warp device.
        seed: seed of the block and the velocities (default ``scene.run.seed``).
        settings: wall method parameters (default :class:`WallSettings`; one patch per plate for
            ``plates``).
        initial_flow: start the fluid with the plate-channel profile of the expected mean velocity
            instead of at rest (shortens the development of the flow).
        cells: append the scene's cells; False builds its fluid alone (at the cells' dt), e.g. for
            the flow-only pre-run (``warpdld.flow_prerun``).

    Returns:
        (model, state, walls, meta): Model and State of ``warpdld.model``; a :class:`warpdld.walls.Walls`
        to pass to ``Simulation(walls=...)`` (None for ``box``); meta: dict with ``params``, ``units``,
        ``report`` (from :func:`warpdld.fluid.choose_parameters`), ``geometry``, ``meshes`` (trimesh),
        ``body_force`` [k_BT/µm], ``body_force_pN``, ``mean_velocity_estimate`` [µm/τ], counts, and
        ``cells``: the :class:`warpdld.cells.CellsInFluid` to pass to ``Simulation(cells=...)`` (or None).
    """
    seed = scene.run.seed if seed is None else int(seed)
    params, units, report = fluid_parameters(scene)
    run_params = step_parameters(scene, params, units, report)  # checks run.dt_s before any work
    geometry = SolidGeometry.from_scene(scene.geometry, wall_thickness_um=params.cutoff)
    if settings is None:
        settings = WallSettings(patch_um=max(geometry.cell_um)) if geometry.kind == "plates" else WallSettings()
    lengths, shift, tiles = _block_lengths(geometry, 2.0 * (params.cutoff + params.skin))
    block, mean_density = equilibrated_block(params, lengths, shift, seed, device)
    params = calibrated_parameters(run_params, mean_density)
    x = wrap_host(tile_block(block, lengths, shift, tiles, geometry.z_range_um), geometry)
    d, _, _ = geometry.signed_distance(x, device=device)
    keep = d >= -geometry.wall_thickness_um
    x, d = x[keep], d[keep]
    types = np.where(d >= 0.0, FLUID_OUTER, WALL).astype(np.int32)

    u_target = scene.flow_speed_um_s * 1e-6 / units.velocity_m_s
    shear = scene.flow.drive == "shear"
    force, u_mean = drive_force(scene, geometry, params, units, report)
    rng = np.random.default_rng(seed + 1)
    fluid = types == FLUID_OUTER
    v = np.zeros_like(x)
    v[fluid] = rng.normal(0.0, math.sqrt(params.kT / params.mass), (int(fluid.sum()), 3))
    v[fluid] -= v[fluid].mean(axis=0)
    if initial_flow and geometry.has_plates and not shear:
        h = geometry.cell_um[2]
        v[fluid, 0] += 6.0 * u_mean * x[fluid, 2] * (h - x[fluid, 2]) / h**2
    plate_speed = u_target if shear else 0.0  # the plates move at ±γ̇h/2 (frozen particles with a velocity)
    if shear:
        h = geometry.cell_um[2]
        v[~fluid, 0] = np.where(x[~fluid, 2] > 0.5 * h, plate_speed, -plate_speed)
        v[~fluid, 1:] = 0.0
        v[fluid, 0] += plate_speed * (2.0 * x[fluid, 2] / h - 1.0)  # start on the Couette profile
    omega = np.zeros_like(x)
    if params.spin:
        omega[fluid] = rng.normal(0.0, math.sqrt(params.kT / params.inertia), (int(fluid.sum()), 3))
    box = geometry.box()
    model = make_model(types, params.mass, params.inertia, (box.lengths[0], box.lengths[1], box.lengths[2]),
                       (bool(box.periodic[0]), bool(box.periodic[1]), bool(box.periodic[2])), box.shift,
                       device=device)
    model.set_body_force((force, 0.0, 0.0))
    state = make_state(x, v, omega, device=device)
    walls = None
    if geometry.kind != "box":
        walls = Walls(geometry, params, model.replica_count, force, u_mean,
                      scene.flow.zero_lateral_flux and geometry.kind == "dld", settings, device,
                      plate_speed=plate_speed)
    meta = {"params": params, "units": units, "report": report, "geometry": geometry,
            "meshes": geometry.meshes(), "body_force": force, "body_force_pN": force * units.force_N * 1e12,
            "mean_velocity_estimate": u_mean, "mach_estimate": u_target / params.sound_speed,
            "plate_speed": plate_speed,
            "fluid_count": int(fluid.sum()),
            "wall_count": int((~fluid).sum()), "block_lengths_um": lengths, "cells": None}
    if scene.cells.count and cells:
        from .cells import add_cells

        model, state, meta["cells"] = add_cells(scene, model, state, meta, device)
    return model, state, walls, meta


def build_run(scene, device, developed=None, flow_info=None):
    """Model, State, Walls and meta of a run (as :func:`build`): the scene as built, or, after a
    flow-only pre-run (``flow_info``, ``warpdld.flow_prerun.DevelopedFlow.info``), its developed fluid
    (``developed``: the DevelopedFlow; None on resume, where the checkpoint holds the state) with the
    cell appended, its moduli from the measured u_max."""
    from .errors import RunError

    if flow_info is None:
        model, state, walls, meta = build(scene, device)
        meta["requested_body_force"] = meta["body_force"]
        return model, state, walls, meta
    from .cells import add_cells
    from .flow_prerun import flow_only_scene, load_into

    model, state, walls, meta = build(flow_only_scene(scene), device, cells=False)
    if developed is not None:
        load_into(developed, model, state, walls)
    meta["requested_body_force"] = meta["body_force"]
    meta["body_force"] = float(flow_info["body_force"])
    meta["body_force_pN"] = meta["body_force"] * meta["units"].force_N * 1e12
    # the Ca rule's γ̇ = u_max/G with the pre-run's u_max ("captured from simulations without RBCs");
    # warpdld.cells.cell_parameters reads u_max from flow.target_umax_um_s
    if not flow_info["measured"]["u_max_um_s"] > 0.0:
        raise RunError(f"the flow-only pre-run measured u_max = {flow_info['measured']['u_max_um_s']:.3g} µm/s: "
                       "no flow to set the capillary number from (a longer flow.prerun_steps?)", exit_code=3)
    measured = dataclasses.replace(scene, flow=dataclasses.replace(
        scene.flow, target_umax_um_s=float(flow_info["measured"]["u_max_um_s"])))
    model, state, meta["cells"] = add_cells(measured, model, state, meta, device)
    return model, state, walls, meta


def make_simulation(scene, device, model, state, walls, meta, *, developed: bool):
    """The Simulation of :func:`build_run`'s parts, with the flow samplers that ``output.fields``
    asks for (``sampler``: the whole cell; ``gap_sampler``: the DLD gap plane, for u_max and β),
    averaging from ``output.flow_average_start_step`` (-1: at once after a pre-run, ``developed``,
    else after two viscous times G²ρ/η, the flow's development)."""
    from .flow_prerun import flow_sampler
    from .simulation import Simulation

    sim = Simulation(model, state, meta["params"], device=device, seed=scene.run.seed, walls=walls,
                     cells=meta["cells"], meta=meta)
    if walls is not None and "flow_field" in scene.output.fields:
        start = scene.output.flow_average_start_step
        if start < 0:
            start = 0 if developed else int(2.0 * meta["report"]["steps_per_viscous_time_G2_over_nu"])
        sim.add_sampler("sampler", flow_sampler(scene, walls, meta, start_step=start))
        if scene.geometry.kind == "dld":
            sim.add_sampler("gap_sampler", walls.gap_sampler(10, start_step=start))
    return sim


def build_simulation(scene, device, developed=None, flow_info=None):
    """:func:`build_run` then :func:`make_simulation`: the scene's run as one object."""
    model, state, walls, meta = build_run(scene, device, developed, flow_info)
    return make_simulation(scene, device, model, state, walls, meta, developed=flow_info is not None)
