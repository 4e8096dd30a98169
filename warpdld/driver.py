"""The `warpdld run` job: scene → build → Simulation → reports, checkpoints, resume.

Contract with the CLI (``warpdld.cli``): ``run_scene(scene, out_dir, device, resume) -> exit code``.
Bad input is raised as ``InputError`` during setup only (before anything useful exists), so the CLI can
remove a directory it created; once the loop runs nothing is deleted and data is flushed after every
report. Files in ``out_dir``:

- ``<output.h5_name>`` (``warpdld.io.h5`` layout): ``/stats`` one row per report; ``/fields/flow_field``
  the flow field averaged over each report window; ``/fields/cell`` the cell's unwrapped vertices per
  report (``vertices_um``) and ``/static/cell`` its triangles; ``/fields/particles`` the moving
  particles' positions in id order; ``/static/walls`` the solid meshes; ``/analysis`` attributes with
  the final flow summary (u_max, U_ave, Re, Ma, β, 2β, ...) and, with a cell, the cell's (I_d and
  mode, a/a0, W_eff, θ, θ_D, d_far, d_close: ``warpdld.analysis.dld_cell``; prefixed ``cell_``).
- ``checkpoint.ckpt`` (``warpdld.io.checkpoint``): written atomically every ``run.checkpoint_interval``
  steps, at the end and on SIGINT/SIGTERM; ``--resume`` continues from it bit-exactly (the simulation,
  wall controllers and flow sums are all in it, and the pair noise is keyed on the step).

Order at a step S that is both a report and a checkpoint: the report row for S is written and flushed,
then the checkpoint; on resume the HDF5 file is cut back to rows with step ≤ S.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time

import numpy as np

from . import __version__
from .errors import InputError
from .io.checkpoint import load_checkpoint, save_checkpoint
from .io.h5 import H5Writer
from .kernels.particle_types import WALL
from .scene import scene_to_dict

CHECKPOINT_NAME = "checkpoint.ckpt"
RE_LIMIT, MA_LIMIT = 0.3, 0.01


def derived_numbers(scene, meta) -> dict:
    """Dimensionless groups and scales of a run (printed at the start, stored in the output).

    Re and Ma are estimates for the drive (u_max = flow.target_umax_um_s, scaled by an explicit
    flow.body_force_pN); the measured values from the flow field are in ``/analysis`` at the end. Ca = γ̇ η D_r/µ with γ̇ = u_max/G and
    Ca_κ = γ̇ η D_r³/κ use the scene's cell parameters (flow only: what a cell of them would see).
    """
    params, units, report = meta["params"], meta["units"], meta["report"]
    g, c, f = scene.geometry, scene.cells, scene.fluid
    # the drive sets u_max: the target, or the target scaled by an explicit body force (the shear
    # drive: the plates' speed γ̇h/2)
    scale = meta["body_force"] / meta["design_body_force"] if meta["design_body_force"] > 0 else 1.0
    u_max = scene.flow_speed_um_s * scale
    shear_rate = scene.flow_shear_rate_per_s * scale  # 1/s
    d_r = math.sqrt(c.area_um2 / math.pi)  # µm
    kT = 1.380649e-23 * f.temperature_K
    if scene.flow.capillary_number > 0.0:
        mu = shear_rate * f.viscosity_Pas * d_r * 1e-6 / scene.flow.capillary_number
        kappa = mu * (d_r * 1e-6) ** 2 / c.fvk_number
    else:
        mu, kappa = c.shear_modulus_uN_m * 1e-6, c.bending_kT * kT
    dt_s = params.dt * units.time_s
    u_ave = meta["mean_velocity_estimate"] * units.velocity_m_s * 1e6  # µm/s
    passage_um = g.spacing_um if g.kind == "dld" else scene.box_um[0]
    return {
        "Re": float(report["reynolds"]) * scale, "Ma": float(report["mach"]) * scale,
        "Ca": shear_rate * f.viscosity_Pas * d_r * 1e-6 / mu,
        "Ca_kappa": shear_rate * f.viscosity_Pas * (d_r * 1e-6) ** 3 / kappa,
        "Gamma": mu * (d_r * 1e-6) ** 2 / kappa,
        "shear_modulus_uN_m": mu * 1e6, "bending_kT": kappa / kT, "D_r_um": d_r,
        "shear_rate_per_s": shear_rate, "u_max_um_s": u_max,
        "U_ave_estimate_um_s": u_ave, "dt_s": dt_s, "dt_sim": params.dt,
        # 0 when there is no mean flow (a box at rest, the shear drive)
        "steps_per_post_passage": passage_um / u_ave / dt_s if u_ave > 1e-9 * u_max else 0.0,
        "body_force_pN": meta["body_force_pN"], "fluid_particles": meta["fluid_count"],
        "wall_particles": meta["wall_count"], "sound_speed_sim": params.sound_speed,
        "eta_sim": params.eta, "time_unit_s": units.time_s,
        **({"inner_fluid_particles": meta["inner_fluid_count"], "membrane_vertices": meta["cells"].membrane.vertex_count,
            "coupling_gamma_sim": meta["cells"].gamma} if meta.get("cells") is not None else {}),
    }


def run_length(scene, dt_s: float) -> int:
    """Steps to run: run.steps, run.time_s, or the first reached when both are set."""
    limits = []
    if scene.run.steps > 0:
        limits.append(scene.run.steps)
    if scene.run.time_s > 0.0:
        limits.append(int(math.ceil(scene.run.time_s / dt_s)))
    return min(limits)


class _Stop:
    """SIGINT/SIGTERM set a flag; the loop then checkpoints at the next block boundary and exits."""

    def __init__(self):
        self.signal = None
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        self.signal = signum

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


def _checkpoint_arrays(sim, samplers) -> dict:
    d = sim.state_dict()
    arrays = {f"state/{k}": v for k, v in d["state"].items()}
    arrays.update({f"model/{k}": v for k, v in d["model"].items()})
    arrays.update({f"cells/{k}": v for k, v in d.get("cells", {}).items()})
    arrays["neighbour_x_ref"] = d["neighbour_x_ref"]
    for name, obj in {"walls": sim.walls, **samplers}.items():
        if obj is not None:
            arrays.update({f"{name}/{k}": v for k, v in _device_arrays(obj).items()})
    return arrays


def _restore(sim, samplers, arrays, seed):
    group = lambda p: {k[len(p) + 1:]: v for k, v in arrays.items() if k.startswith(p + "/")}  # noqa: E731
    sim.load_state_dict({"state": group("state"), "model": group("model"), "seed": seed,
                         "cells": group("cells"), "neighbour_x_ref": arrays["neighbour_x_ref"]})
    for name, obj in {"walls": sim.walls, **samplers}.items():
        if obj is not None:
            for k, v in group(name).items():
                getattr(obj, k).assign(v)


def _device_arrays(obj) -> dict:
    """Host copies of every device array held by ``obj`` (walls, flow samplers): controllers, window
    sums and counters alike, so that a resume continues mid-window exactly as the uninterrupted run
    would."""
    from .simulation import device_arrays

    return {k: v.numpy().copy() for k, v in device_arrays(obj).items()}


def _stats_row(sim, units, params, cell_vertices=None) -> dict:
    """Scalars of one report (host copies of the moving particles); ``cell_vertices`` [n, 3] µm: the
    cell's unwrapped vertices of this report (with a cell)."""
    types = sim.model.particle_type.numpy()
    moving = types != WALL
    v = sim.state.particle_v.numpy()[moving].astype(np.float64)
    mean_v = v.mean(axis=0)
    kinetic = params.mass * ((v - mean_v) ** 2).sum(axis=1).mean() / 3.0
    row = {"time_s": sim.step_count * params.dt * units.time_s, "temperature_kT": kinetic / params.kT,
           "mean_vx_um_s": mean_v[0] * units.velocity_m_s * 1e6,
           "mean_vy_um_s": mean_v[1] * units.velocity_m_s * 1e6,
           "mean_vz_um_s": mean_v[2] * units.velocity_m_s * 1e6,
           "density_max_over_n": float(sim.state.particle_density.numpy()[moving].max() / params.number_density),
           "uncaptured_blocks": sim.uncaptured_blocks, "replayed_blocks": sim.replayed_blocks}
    if sim.walls is not None:
        w = sim.walls.report(sim)
        row.update(reflections=w["reflections"], reflection_fallbacks=w["reflection_fallbacks"],
                   inside_solids=w["inside_now"], lateral_force_pN=w["lateral_force"][0] * units.force_N * 1e12)
    if sim.cells is not None:
        c = sim.cells.report(sim)
        centre = cell_vertices.mean(axis=0)
        row.update(cell_x_um=centre[0], cell_y_um=centre[1], cell_z_um=centre[2], bounces=c["bounces"],
                   bounce_fallbacks=c["bounce_fallbacks"], cell_area_deviation=c["area_deviation"],
                   cell_volume_deviation=c["volume_deviation"])
    if not all(np.isfinite(x) for x in row.values()):
        raise FloatingPointError(f"non-finite observable at step {sim.step_count}: {row}")
    return row


def run_scene(scene, out_dir: str, device: str, resume: bool) -> int:
    """Run ``scene`` on ``device`` into ``out_dir``; see the module docstring. Returns the exit code."""
    from .builder import build, estimate_body_force
    from .simulation import Simulation
    from .walls import FlowSampler

    if scene.output.usd and not {"cell", "particles"} & set(scene.output.fields):
        raise InputError("output.usd", True, "false, or output.fields with `cell` or `particles` (what the "
                         "USD trajectory is made of)")
    if scene.output.usd and "particles" not in scene.output.fields and not scene.cells.count:
        raise InputError("output.usd", True, "false, or output.fields with `particles` (a flow-only scene "
                         "has no cell to export)")
    model, state, walls, meta = build(scene, device)
    cells = meta["cells"]
    meta["design_body_force"] = 0.0 if scene.flow.drive == "shear" else estimate_body_force(
        meta["geometry"], meta["params"], scene.flow.target_umax_um_s * 1e-6 / meta["units"].velocity_m_s)[0]
    params, units = meta["params"], meta["units"]
    derived = derived_numbers(scene, meta)
    print(f"warpdld {__version__} on {device}: {scene.source}", flush=True)
    for k in ("Re", "Ma", "Ca", "Ca_kappa", "Gamma", "dt_s", "steps_per_post_passage", "body_force_pN",
              "fluid_particles", "wall_particles") + (("inner_fluid_particles", "coupling_gamma_sim")
                                                     if cells is not None else ()):
        print(f"  {k:24s} {derived[k]:.6g}", flush=True)
    if not scene.run.force:
        if derived["Re"] >= RE_LIMIT:
            raise InputError("run.force", False, f"true to start with Re = {derived['Re']:.3g} >= {RE_LIMIT}")
        if derived["Ma"] >= MA_LIMIT:
            raise InputError("run.force", False, f"true to start with Ma = {derived['Ma']:.3g} >= {MA_LIMIT}")
    total = run_length(scene, derived["dt_s"])
    os.makedirs(out_dir, exist_ok=True)
    h5_path = os.path.join(out_dir, scene.output.h5_name)
    ckpt_path = os.path.join(out_dir, CHECKPOINT_NAME)
    if resume and not os.path.exists(ckpt_path):
        raise InputError("--resume", out_dir, f"a directory holding {CHECKPOINT_NAME}")

    sim = Simulation(model, state, params, device=device, seed=scene.run.seed, cells=cells)
    sim.walls = walls
    sampler = gap_sampler = None
    if walls is not None and "flow_field" in scene.output.fields:
        start = scene.output.flow_average_start_step
        if start < 0:
            start = int(2.0 * meta["report"]["steps_per_viscous_time_G2_over_nu"])
        sampler = _flow_sampler(scene, walls, meta, FlowSampler, start_step=start)
        if scene.geometry.kind == "dld":  # the gap plane, for u_max and the first-stream width β
            gap_sampler = walls.gap_sampler(10, start_step=start)
    samplers = {"sampler": sampler, "gap_sampler": gap_sampler}
    if resume:
        arrays, ck = load_checkpoint(ckpt_path)
        if _resume_key(ck.get("config", {})) != _resume_key(scene_to_dict(scene)):
            raise InputError("--resume", out_dir, "a checkpoint of this scene (only run.steps, run.time_s "
                             "and run.checkpoint_interval may change)")
        missing = sorted(set(_checkpoint_arrays(sim, samplers)) - set(arrays))
        if missing:
            raise InputError("--resume", out_dir, f"a checkpoint holding every array of this run (lacks "
                             f"{', '.join(missing[:3])}: written by an older warpdld?)")
        _restore(sim, samplers, arrays, scene.run.seed)
        for one in samplers.values():  # the averaging window began where the first run put it
            if one is not None:
                one.start_step = int(ck["flow_average_start_step"])
        sim.replayed_blocks = int(ck.get("replayed_blocks", 0))  # counted over the whole run
        sim.uncaptured_blocks = int(ck.get("uncaptured_blocks", 0))
        writer = H5Writer.resume(h5_path, ck["step"])
        print(f"  resumed at step {ck['step']}", flush=True)
    else:
        writer = H5Writer(h5_path, scene_to_dict(scene), units.as_dict(), derived)
        for name, mesh in meta["meshes"].items():
            writer.write_static(f"walls/{name}", vertices_um=np.asarray(mesh.vertices, np.float32),
                                triangles=np.asarray(mesh.faces, np.int32))
        if cells is not None:
            writer.write_static("cell", triangles=cells.triangles,
                                initial_vertices_um=cells.unwrapped_vertices(sim)[0].astype(np.float32))
    last_raw = sampler.raw() if sampler is not None else None

    interval, ck_every = scene.output.interval, scene.run.checkpoint_interval
    t0, step0 = time.perf_counter(), sim.step_count

    def checkpoint():
        save_checkpoint(ckpt_path, _checkpoint_arrays(sim, samplers),
                        {"step": sim.step_count, "seed": scene.run.seed, "config": scene_to_dict(scene),
                         "warpdld_version": __version__, "device": device,
                         "flow_average_start_step": sampler.start_step if sampler is not None else 0,
                         "replayed_blocks": sim.replayed_blocks, "uncaptured_blocks": sim.uncaptured_blocks})

    with writer, _Stop() as stop:
        while sim.step_count < total and stop.signal is None:
            s = sim.step_count
            nxt = min(total, (s // interval + 1) * interval, (s // ck_every + 1) * ck_every)
            sim.run(nxt - s)
            s = sim.step_count
            if s % interval == 0 or s == total:
                cell_vertices = cells.unwrapped_vertices(sim)[0] if cells is not None else None
                row = _stats_row(sim, units, params, cell_vertices) if "stats" in scene.output.fields else None
                if row is not None:
                    writer.append("stats", s, **{k: np.float64(v) for k, v in row.items()})
                if cells is not None and "cell" in scene.output.fields:
                    writer.append("fields/cell", s, units={"vertices_um": "µm"},
                                  vertices_um=cell_vertices.astype(np.float32))
                if "particles" in scene.output.fields:
                    x, = sim.particle_arrays_in_id_order("particle_x")
                    moving = np.sort(sim.model.particle_id.numpy()[sim.model.particle_type.numpy() != WALL])
                    writer.append("fields/particles", s, units={"position_um": "µm"},
                                  position_um=x[moving].astype(np.float32))
                if sampler is not None:
                    raw = sampler.raw()
                    window = (raw[0] - last_raw[0], raw[1] - last_raw[1])
                    last_raw = raw
                    if window[1] > 0:
                        f = sampler.field(raw=window)
                        writer.append("fields/flow_field", s, units={"velocity_um_s": "µm/s", "density_per_um3": "µm⁻³"},
                                      velocity_um_s=(f.velocity * units.velocity_m_s * 1e6).astype(np.float32),
                                      density_per_um3=f.density.astype(np.float32))
                writer.flush()
                rate = (s - step0) / max(time.perf_counter() - t0, 1e-9)
                eta = (total - s) / max(rate, 1e-9)
                extra = f"  T={row['temperature_kT']:.3f} kT  <vx>={row['mean_vx_um_s']:.4g} µm/s" if row else ""
                if sim.uncaptured_blocks or sim.replayed_blocks:  # the slow paths of captured runs
                    extra += f"  blocks uncaptured {sim.uncaptured_blocks} replayed {sim.replayed_blocks}"
                print(f"step {s}/{total}  {rate:.3g} steps/s  ETA {eta:.0f} s{extra}", flush=True)
            if s % ck_every == 0 or s == total:
                checkpoint()
        if stop.signal is not None:
            checkpoint()
            print(f"stopped by signal {stop.signal} at step {sim.step_count}; checkpoint written, "
                  f"continue with --resume", file=sys.stderr, flush=True)
            return 128 + int(stop.signal)
        if sampler is not None and sampler.raw()[1] > 0:
            summary = _flow_analysis(scene, sampler, gap_sampler, meta)
            writer.write_attrs("analysis", **summary)
            print("flow: " + json.dumps(summary), flush=True)
        if cells is not None and "cell" in scene.output.fields:
            summary = _cell_analysis(scene, meta, writer.read("fields/cell")["vertices_um"], cells.triangles)
            writer.write_attrs("analysis", **{f"cell_{k}": v for k, v in summary.items() if v is not None})
            print("cell: " + json.dumps(summary), flush=True)
    if scene.output.usd:
        from .io.usd import export_usd

        export_usd(h5_path, os.path.join(out_dir, "trajectory.usda"),
                   "cell" if cells is not None and "cell" in scene.output.fields else "particles",
                   scene.output.usd_interval or scene.output.interval)
    return 0


def _cell_analysis(scene, meta, vertices, triangles) -> dict:
    """The cell's summary over its stored frames (``warpdld.analysis.dld_cell.summarise``): I_d and
    the mode for dld, shape and orientation statistics, and d_far, d_close at the post top."""
    from .analysis.dld_cell import cell_dynamics, displacement_index, post_distances, summarise

    g = scene.geometry
    dynamics = cell_dynamics(np.asarray(vertices, np.float64), triangles)
    if g.kind != "dld" or len(vertices) < 2:
        return summarise(None, dynamics, None)
    c = dynamics.centroid
    moved = c[-1, 0] > c[0, 0] and g.row_shift_um > 0.0  # I_d needs a downstream path and a shift
    displacement = displacement_index(c[:, 0], c[:, 1], g.spacing_um, g.row_shift_um) if moved else None
    posts = post_distances(np.asarray(vertices, np.float64), meta["geometry"].post_centre_um,
                           0.5 * g.post_diameter_um, g.spacing_um, g.row_shift_um, centroids_um=c)
    return summarise(displacement, dynamics, posts)


def _resume_key(config: dict) -> dict:
    """What must match between a checkpoint and the scene that resumes it."""
    c = {k: v for k, v in config.items() if k not in ("source", "overrides")}
    c["run"] = {k: v for k, v in c.get("run", {}).items() if k not in ("steps", "time_s", "checkpoint_interval")}
    return c


def _flow_sampler(scene, walls, meta, FlowSampler, start_step: int):
    """Grid over the whole cell (bins of output.flow_grid_um) sampled every 10 steps."""
    lx, ly, lz = meta["geometry"].cell_um
    b = scene.output.flow_grid_um
    dims = [max(1, int(round(L / b))) for L in (lx, ly, lz)]
    return FlowSampler(walls, (0.0, 0.0, 0.0), (lx / dims[0], ly / dims[1], lz / dims[2]), dims, 10,
                       start_step=start_step)


def _flow_analysis(scene, sampler, gap_sampler, meta) -> dict:
    """Flow summary of the time-averaged field: u_max (gap profile for dld), U_ave, flux, Re, Ma, the
    mean-flow angle and, for dld, β and 2β for the run's Δλ beside Inglis' parabolic estimate."""
    from .analysis.flow import flow_summary, gap_profile

    params, units = meta["params"], meta["units"]
    geometry = meta["geometry"]
    field = sampler.field()
    g = scene.geometry
    gap = g.gap_um if g.kind == "dld" else scene.box_um[2]
    profile = gap_profile(gap_sampler.field()) if gap_sampler is not None and gap_sampler.raw()[1] else None
    out = flow_summary(field, geometry.fluid_volume_um3(), geometry.cell_um[0], mass=params.mass,
                       number_density=params.number_density, viscosity=params.eta,
                       sound_speed=params.sound_speed, gap_um=gap, gap=profile,
                       row_shift_um=g.row_shift_um if g.kind == "dld" else 0.0)
    out["u_max_um_s"] = out["u_max"] * units.velocity_m_s * 1e6
    out["U_ave_um_s"] = out["U_ave"] * units.velocity_m_s * 1e6
    out["samples"] = int(field.samples)
    return {k: float(v) for k, v in out.items()}
