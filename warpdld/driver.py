"""The `warpdld run` job: scene → [flow-only pre-run] → build → Simulation → reports, checkpoints,
verdict, resume.

Contract with the CLI (``warpdld.cli``): ``run_scene(scene, out_dir, device, resume, *, flow_cache=None)
-> exit code``. Bad input is raised as ``InputError`` during setup only (before anything useful
exists): the checks that need no particles (``builder.check_scene``, the flow cache, on resume the
checkpoint and the output file) come before anything is written, and a later one (Re of the
pre-run's flow) removes the directory levels this call created; an existing directory keeps its
files as they were. The output directory is checked for writability and free space before any
work. Once the loop runs nothing is deleted and data is flushed after every report; a failure
then is a ``RunError`` (one line; exit 2 when the output cannot be written, 3 when the simulation
failed) and any other exception becomes a ``RunError`` with exit 3 whose traceback is in
``<out_dir>/error.log``.

A cell run (a cell and a body-force drive in dld or plates) first develops the flow without the cell
(``warpdld.flow_prerun``; cached in ``flow_cache``, default ``$WARPDLD_CACHE/flows``), measures u_max
and U_ave, sets the membrane moduli for the requested Ca from the measured u_max, and places the
cell into that developed flow. The requested and the realised numbers (Ca, u_max, U_ave, Re, Ma,
steps per post passage) are printed at the start and stored (``derived_json``).

A dld cell run ends on its verdict (``warpdld.analysis.dld_cell.verdict``, docs/cells.md): after
``run.rows`` rows (default 2n), or earlier when a zigzag is confirmed, unless ``run.steps`` or
``run.time_s`` end it first. The summary (mode, I_d, rows, u_RBC/U_ave, θ, W_eff, d_far, d_close)
is printed and stored in ``/analysis``.

Files in ``out_dir``:

- ``<output.h5_name>`` (``warpdld.io.h5`` layout): ``/stats`` one row per report; ``/fields/flow_field``
  the flow field averaged over each report window; ``/fields/cell`` the cell's unwrapped vertices per
  report (``vertices_um``) and ``/static/cell`` its triangles; ``/fields/particles`` the moving
  particles' positions in id order; ``/static/walls`` the solid meshes; ``/analysis`` attributes with
  the final flow summary (u_max, U_ave, Re, Ma, β, 2β, ...) and, with a cell, the cell's (the verdict,
  I_d and mode, u_RBC/U_ave, a/a0, W_eff, θ, θ_D, d_far, d_close: ``warpdld.analysis.dld_cell``;
  prefixed ``cell_``).
- ``checkpoint.ckpt`` (``warpdld.io.checkpoint``): written atomically every ``run.checkpoint_interval``
  steps, at the end, on SIGINT/SIGTERM and by the watchdog (then of the last good report);
  ``--resume`` continues from it bit-exactly (the simulation, wall controllers, flow sums, the
  pre-run's numbers and the centroid track are all in it, and the pair noise is keyed on the step).
- ``log.jsonl``: one JSON object per line: ``start`` (derived numbers), one ``report`` per report
  (step, steps/s, rows, I_d, mode, ETA), ``end`` (the summary) or ``error``.
- ``error.log``: the traceback of an internal error (exit 3).

Order at a step S that is both a report and a checkpoint: the report row for S is written and flushed,
then the checkpoint; on resume the HDF5 file is cut back to rows with step ≤ S.

Watchdog (issue 15.4): at every report the run checks for non-finite positions or velocities, moving
particles inside a solid, cytosol outside its cell's bounding sphere and a membrane vertex at a
non-finite position; a failure writes the checkpoint of the last good report and ends with exit 3
naming the step. A report that does not come within ``run.stall_timeout_s`` (wall clock) ends the run
the same way from a watchdog thread (a kernel that never returns cannot be interrupted otherwise).
"""
from __future__ import annotations

import errno
import json
import math
import os
import shutil
import signal
import sys
import threading
import time
import traceback

import numpy as np

from . import __version__
from .errors import InputError, RunError
from .io.checkpoint import load_checkpoint, save_checkpoint
from .io.h5 import H5Writer, check_output_file
from .io.paths import check_output_path
from .kernels.particle_types import FLUID_INNER, MEMBRANE, NAMES, WALL
from .scene import scene_to_dict

CHECKPOINT_NAME = "checkpoint.ckpt"
LOG_NAME = "log.jsonl"
ERROR_LOG_NAME = "error.log"
#: Smallest default stall timeout [s] (``run.stall_timeout_s`` = 0: ten times the slowest report).
MIN_STALL_TIMEOUT_S = 600.0
#: Bytes per particle of one checkpoint (state, model, list reference) and the headroom asked for.
_CHECKPOINT_BYTES_PER_PARTICLE = 120
_MIN_FREE_BYTES = 64 * 2**20
# the report temperature's bins [µm]: the driven profile's spread inside one adds ≲ 0.1 % to k_BT in the
# paper's cell at u_max = 1000 µm/s (≈ 0.6 % about the cell's mean velocity), and bins down to 0.5 µm
# add no bias of their own (tools/check_report_temperature.py, docs/output.md)
THERMAL_BIN_UM = 1.0


def derived_numbers(scene, meta, flow=None) -> dict:
    """Dimensionless groups and scales of a run (printed at the start, stored in the output).

    Requested (``*_requested``): the design of the scene: u_max = flow.target_umax_um_s (scaled by an
    explicit flow.body_force_pN), Re and Ma of the fluid chooser, U_ave from the builder's estimate,
    Ca = flow.capillary_number (or what the scene's µ gives at the design shear rate).

    Realised (the plain names): with a flow-only pre-run (``flow``: ``DevelopedFlow.info()``) u_max,
    U_ave, Re and Ma are the pre-run's measurements, γ̇ = u_max/G (the paper's), and Ca =
    γ̇ η D_r/µ and Ca_κ = γ̇ η D_r³/κ use the moduli the cell got (``meta["cell_parameters"]``); the
    steps per post passage are λ/(U_ave dt). Without a pre-run the realised numbers are the requested
    ones (``flow_measured`` False); the measured flow of a flow-only run is in ``/analysis`` at the end.
    """
    from .builder import estimate_body_force

    params, units, report = meta["params"], meta["units"], meta["report"]
    g, c, f = scene.geometry, scene.cells, scene.fluid
    design = meta.get("design_body_force")
    if design is None:
        design = 0.0 if scene.flow.drive == "shear" else estimate_body_force(
            meta["geometry"], params, scene.flow.target_umax_um_s * 1e-6 / units.velocity_m_s)[0]
    requested_force = meta.get("requested_body_force", meta["body_force"])
    # the drive sets u_max: the target, or the target scaled by an explicit body force (the shear
    # drive: the plates' speed γ̇h/2)
    scale = requested_force / design if design > 0 else 1.0
    u_req = scene.flow_speed_um_s * scale
    shear_req = scene.flow_shear_rate_per_s * scale  # 1/s
    d_r = math.sqrt(c.area_um2 / math.pi)  # µm
    kT = 1.380649e-23 * f.temperature_K
    dt_s = params.dt * units.time_s
    u_ave_req = meta["mean_velocity_estimate"] * units.velocity_m_s * 1e6  # µm/s, for the requested force
    passage_um = g.spacing_um if g.kind == "dld" else scene.box_um[0]
    if flow is not None:
        m = flow["measured"]
        gap = g.gap_um if g.kind == "dld" else scene.box_um[2]
        u_max, u_ave, re, ma = m["u_max_um_s"], m["U_ave_um_s"], m["Re"], m["Ma"]
        shear_rate = u_max / gap
    else:
        u_max, u_ave = u_req, u_ave_req
        re, ma = float(report["reynolds"]) * scale, float(report["mach"]) * scale
        shear_rate = shear_req
    cell_params = meta.get("cell_parameters")
    if cell_params is not None:
        mu, kappa = cell_params.shear_modulus * 1e-6, cell_params.bending_rigidity * kT
    elif scene.flow.capillary_number > 0.0:
        mu = shear_rate * f.viscosity_Pas * d_r * 1e-6 / scene.flow.capillary_number
        kappa = mu * (d_r * 1e-6) ** 2 / c.fvk_number
    else:
        mu, kappa = c.shear_modulus_uN_m * 1e-6, c.bending_kT * kT
    scene_mu = c.shear_modulus_uN_m * 1e-6
    cell = {}
    if meta.get("cells") is not None:
        # the cell's inertia: its mass (vertices and cytosol, ``scene.CYTOSOL_MASS_MODES``) over the fluid it
        # displaces, and its Stokes number St = τ_p γ̇, τ_p = (2/9) ρ_cell (D_r/2)²/η of a sphere
        mass = (meta["cells"].membrane.vertex_count * params.vertex_mass_scale
                + meta["inner_fluid_count"] * params.inner_mass_scale) * params.mass
        density_ratio = mass / (params.mass * params.number_density * c.volume_um3)
        cell = {"inner_fluid_particles": meta["inner_fluid_count"],
                "membrane_vertices": meta["cells"].membrane.vertex_count,
                "coupling_gamma_sim": meta["cells"].gamma, "cell_density_ratio": density_ratio,
                "cell_stokes_number": 2.0 / 9.0 * density_ratio * params.mass * params.number_density
                * (0.5 * d_r) ** 2 * shear_rate * units.time_s / params.eta}
    per_passage = lambda u: passage_um / u / dt_s if u > 1e-9 * max(u_req, 1e-30) else 0.0  # noqa: E731
    return {
        "Re": re, "Ma": ma,
        "Ca": shear_rate * f.viscosity_Pas * d_r * 1e-6 / mu,
        "Ca_kappa": shear_rate * f.viscosity_Pas * (d_r * 1e-6) ** 3 / kappa,
        "Gamma": mu * (d_r * 1e-6) ** 2 / kappa,
        "u_max_um_s": u_max, "U_ave_um_s": u_ave,
        # 0 when there is no mean flow (a box at rest, the shear drive)
        "steps_per_post_passage": per_passage(u_ave),
        "Re_requested": float(report["reynolds"]) * scale, "Ma_requested": float(report["mach"]) * scale,
        "Ca_requested": scene.flow.capillary_number or shear_req * f.viscosity_Pas * d_r * 1e-6 / scene_mu,
        "u_max_requested_um_s": u_req, "U_ave_requested_um_s": u_ave_req,
        "steps_per_post_passage_requested": per_passage(u_ave_req),
        "flow_measured": flow is not None,
        "shear_modulus_uN_m": mu * 1e6, "bending_kT": kappa / kT, "D_r_um": d_r,
        "shear_rate_per_s": shear_rate, "dt_s": dt_s, "dt_sim": params.dt,
        "body_force_pN": meta["body_force_pN"], "fluid_particles": meta["fluid_count"],
        "wall_particles": meta["wall_count"], "sound_speed_sim": params.sound_speed,
        "eta_sim": params.eta, "time_unit_s": units.time_s,
        **({"prerun_steps": int(flow["steps"]), "prerun_rounds": len(flow["rounds"]),
            "prerun_loaded": bool(flow["loaded"])} if flow is not None else {}),
        **cell,
    }


#: Rows of the start-of-run table: (label, realised key, requested key or None).
_START_TABLE = (("Ca", "Ca", "Ca_requested"), ("u_max [µm/s]", "u_max_um_s", "u_max_requested_um_s"),
                ("U_ave [µm/s]", "U_ave_um_s", "U_ave_requested_um_s"), ("Re", "Re", "Re_requested"),
                ("Ma", "Ma", "Ma_requested"),
                ("steps per post passage", "steps_per_post_passage", "steps_per_post_passage_requested"),
                ("Ca_kappa", "Ca_kappa", None), ("Gamma", "Gamma", None), ("shear rate [1/s]", "shear_rate_per_s", None),
                ("mu [µN/m]", "shear_modulus_uN_m", None), ("dt [s]", "dt_s", None),
                ("body force [pN]", "body_force_pN", None), ("fluid particles", "fluid_particles", None),
                ("wall particles", "wall_particles", None), ("inner fluid particles", "inner_fluid_particles", None),
                ("coupling gamma [sim]", "coupling_gamma_sim", None),
                ("cell density / fluid's", "cell_density_ratio", None), ("cell Stokes number", "cell_stokes_number", None))


def format_derived(derived: dict) -> list[str]:
    """The start-of-run table: requested beside realised (measured in the flow-only pre-run)."""
    head = "realised (pre-run)" if derived.get("flow_measured") else "realised (= design)"
    lines = [f"  {'':24s} {'requested':>14s} {head:>20s}"]
    for label, key, req in _START_TABLE:
        if key in derived:
            r = f"{derived[req]:.6g}" if req else ""
            lines.append(f"  {label:24s} {r:>14s} {derived[key]:>20.6g}")
    return lines


def run_length(scene, dt_s: float) -> int | None:
    """Steps to run: run.steps, run.time_s, or the first reached when both are set; None when neither
    is set (a dld cell run, which ends at its verdict)."""
    limits = []
    if scene.run.steps > 0:
        limits.append(scene.run.steps)
    if scene.run.time_s > 0.0:
        limits.append(int(math.ceil(scene.run.time_s / dt_s)))
    return min(limits) if limits else None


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


def thermal_kinetic(v: np.ndarray, mass: np.ndarray, x: np.ndarray | None = None, box_um=None,
                    bin_um: float = THERMAL_BIN_UM) -> float:
    """The kinetic temperature [energy] of velocities ``v`` [n, 3] with masses ``mass`` [n] about the
    local flow: in each cubic bin of about ``bin_um`` (positions ``x`` [n, 3] µm wrapped into the box
    of lengths ``box_um``; whole bins per box length) the mass-weighted mean velocity ū_b is taken off,
    and Σ m |v − ū_b|² / 3(n − bins) counts the three degrees of freedom each bin's mean takes
    (the unbiased estimator: E Σ_b m |v − ū_b|² = 3 k_BT (n_b − 1)). Without ``x``, or when every
    particle has a bin of its own: one bin."""
    return float(group_thermal_kinetic(v, mass, np.zeros(len(v), np.int64), 1, x, box_um, bin_um)[0])


def group_thermal_kinetic(v: np.ndarray, mass: np.ndarray, group: np.ndarray, groups: int,
                          x: np.ndarray | None = None, box_um=None, bin_um: float = THERMAL_BIN_UM) -> np.ndarray:
    """``thermal_kinetic`` of each group g < ``groups`` of the particles (``group`` [n] int: a batch's
    replicas), all in one pass of ``np.bincount`` over (group, bin) keys: no per-group masks, no sort.
    Every sum runs over a group's particles in array order, so a group's value does not depend on the
    other groups (a batched replica reports its run alone's temperature, bit for bit)."""
    group = np.asarray(group, np.int64)
    if x is None:
        bin_of, bin_count = np.zeros(len(v), np.int64), 1
    else:
        lengths = np.asarray(box_um, np.float64)
        bins = np.maximum(1, np.round(lengths / bin_um)).astype(np.int64)
        ijk = np.minimum((np.mod(x, lengths) / (lengths / bins)).astype(np.int64), bins - 1)
        bin_of, bin_count = (ijk[:, 0] * bins[1] + ijk[:, 1]) * bins[2] + ijk[:, 2], int(bins.prod())
    n = np.bincount(group, minlength=groups)
    energy, weight = _deviation_energy(v, mass, group * bin_count + bin_of, groups * bin_count)
    used = np.count_nonzero(weight.reshape(groups, bin_count), axis=1)
    own_bins = (used == n) & (n > 1)
    if own_bins.any():  # one bin where every particle has a bin of its own
        energy = np.where(own_bins[group], _deviation_energy(v, mass, group, groups)[0], energy)
    energy = np.bincount(group, weights=energy, minlength=groups)
    dof = 3.0 * (n - np.where(own_bins, 1, used))
    return np.divide(energy, dof, out=np.full(groups, np.nan), where=dof > 0)


def _deviation_energy(v: np.ndarray, mass: np.ndarray, key: np.ndarray, keys: int):
    """Per particle m |v − ū_key|² (ū_key the mass-weighted mean velocity of its key) and the mass of
    each key [keys]."""
    weight = np.bincount(key, weights=mass, minlength=keys)
    mean = np.stack([np.bincount(key, weights=mass * v[:, a], minlength=keys) for a in range(3)], axis=1)
    mean /= np.where(weight > 0, weight, 1.0)[:, None]
    return mass * ((v - mean[key]) ** 2).sum(axis=1), weight


def velocity_stats(v: np.ndarray, mass: np.ndarray, step: int, params, units, x: np.ndarray | None = None,
                   box_um=None, group: np.ndarray | None = None, groups: int = 1):
    """The report's time, temperature and mean velocity of moving particles' velocities ``v`` [n, 3]
    and masses ``mass`` [n] (float64, sim units): the run job's and each batched replica's
    (``sweep.batch_point``: ``group`` [n] the replica of each particle, one dict per replica of
    ``groups``; without ``group``, one dict). The temperature is about the local flow
    (``group_thermal_kinetic``: 1 µm bins of positions ``x`` [n, 3] µm in the box ``box_um``; without
    ``x`` about the mean velocity, the flow's profile included). Sums run in array order per group."""
    grouped = group is not None
    group = np.asarray(group, np.int64) if grouped else np.zeros(len(v), np.int64)
    kinetic = group_thermal_kinetic(v, mass, group, groups, x, box_um)
    n = np.maximum(np.bincount(group, minlength=groups), 1)
    mean_v = np.stack([np.bincount(group, weights=v[:, a], minlength=groups) for a in range(3)], axis=1) / n[:, None]
    rows = [{"time_s": step * params.dt * units.time_s, "temperature_kT": kinetic[g] / params.kT,
             **{f"mean_v{a}_um_s": mean_v[g, k] * units.velocity_m_s * 1e6 for k, a in enumerate("xyz")}}
            for g in range(groups)]
    return rows if grouped else rows[0]


def moving_velocity_stats(sim, moving: np.ndarray, params, units, groups: int | None = None):
    """``velocity_stats`` of the simulation's moving particles now (``moving`` [N] bool: the particles
    that are not walls), from host copies in float64: one dict, or with ``groups`` one per replica. The
    run job and a batch both report through here, so a batched replica's row is its run alone's."""
    m, s = sim.model, sim.state
    host = lambda a: a.numpy()[moving].astype(np.float64)  # noqa: E731
    group = None if groups is None else m.particle_replica.numpy()[moving]
    return velocity_stats(host(s.particle_v), host(m.particle_mass), sim.step_count, params, units,
                          host(s.particle_x), m.box_lengths, group=group, groups=groups or 1)


def _stats_row(sim, units, params, cell_vertices=None) -> dict:
    """Scalars of one report (host copies of the moving particles); ``cell_vertices`` [n, 3] µm: the
    cell's unwrapped vertices of this report (with a cell)."""
    moving = sim.model.particle_type.numpy() != WALL
    row = moving_velocity_stats(sim, moving, params, units)
    row["density_max_over_n"] = float(sim.state.particle_density.numpy()[moving].max() / params.number_density)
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


# ---- the watchdog ----------------------------------------------------------------------------------

def health_problem(sim, cell_radius_um: float | None = None) -> str | None:
    """What is wrong with the simulation now, in words, or None (host sync):

    - a non-finite position or velocity (the particle's type and index named);
    - moving particles inside a solid (``Walls.count_inside``; 0 after every step by construction);
    - with a cell, cytosol (FLUID_INNER) farther than ``cell_radius_um`` × 1.5 from its cell's vertex
      mean, minimum image: fluid labels leaking through the membrane.
    """
    types = sim.model.particle_type.numpy()
    for name in ("particle_x", "particle_v"):
        a = getattr(sim.state, name).numpy()
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            what = "position" if name == "particle_x" else "velocity"
            return (f"non-finite {what} of {int(bad.sum())} particle(s), first a {NAMES[int(types[i])]} "
                    f"particle (index {i})")
    if sim.walls is not None:
        inside = sim.walls.count_inside(sim)
        if inside:
            return f"{inside} moving particle(s) inside a solid"
    if sim.cells is not None and cell_radius_um:
        x = sim.state.particle_x.numpy().astype(np.float64)
        m = sim.model
        centre = x[types == MEMBRANE].mean(axis=0)
        d = x[types == FLUID_INNER] - centre
        lx, ly, lz = m.box_lengths
        k = np.round(d[:, 0] / lx) if m.box_periodic[0] else 0.0
        d[:, 0] -= k * lx
        d[:, 1] -= k * m.box_shift
        if m.box_periodic[1]:
            d[:, 1] -= np.round(d[:, 1] / ly) * ly
        if m.box_periodic[2]:
            d[:, 2] -= np.round(d[:, 2] / lz) * lz
        out = int(np.sum(np.linalg.norm(d, axis=1) > 1.5 * cell_radius_um))
        if out:
            return f"{out} cytosol particle(s) outside the cell (farther than 1.5 × its bounding radius)"
    return None


class _Watchdog:
    """Keeps the last good report's checkpoint on the host and ends a stalled run.

    ``good(step, arrays, meta)`` stores the snapshot of a healthy report; ``fail(reason, step)`` writes
    it as the checkpoint and raises ``RunError`` (exit 3). A daemon thread ends the process (exit 3,
    the snapshot written first) when no ``good`` came for the stall timeout: ``timeout_s`` if > 0, else
    ten times the longest interval between reports so far, at least ``MIN_STALL_TIMEOUT_S``; armed
    from the first report on (the first block compiles kernels)."""

    def __init__(self, ckpt_path: str, timeout_s: float, log):
        self.ckpt_path, self.timeout_s, self.log = ckpt_path, float(timeout_s), log
        self.snapshot = None
        self._last = None
        self._longest = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="warpdld-watchdog")
        self._thread.start()

    def good(self, step: int, arrays: dict, meta: dict):
        now = time.monotonic()
        if self._last is not None:
            self._longest = max(self._longest, now - self._last)
        self.snapshot = (step, arrays, meta)
        self._last = now

    def limit_s(self) -> float:
        return self.timeout_s if self.timeout_s > 0 else max(MIN_STALL_TIMEOUT_S, 10.0 * self._longest)

    def _write_snapshot(self) -> int | None:
        if self.snapshot is None:
            return None
        step, arrays, meta = self.snapshot
        save_checkpoint(self.ckpt_path, arrays, meta)
        return step

    def fail(self, reason: str, step: int):
        good = self._write_snapshot()
        where = f"; checkpoint of step {good} written (the last good report)" if good is not None else ""
        message = f"simulation failed at step {step}: {reason}{where}"
        self.log({"event": "error", "step": step, "message": message})
        raise RunError(message, exit_code=3)

    def _watch(self):
        while not self._stop.wait(1.0):
            if self._last is not None and time.monotonic() - self._last > self.limit_s():
                waited = time.monotonic() - self._last
                good = self._write_snapshot()
                message = (f"warpdld: simulation stalled: no report for {waited:.0f} s after step {good} "
                           f"(limit {self.limit_s():.0f} s, run.stall_timeout_s); checkpoint of step {good} "
                           "written, continue with --resume")
                self.log({"event": "error", "step": good, "message": message})
                print(message, file=sys.stderr, flush=True)
                os._exit(3)

    def close(self):
        self._stop.set()


# ---- output directory, logs, internal errors -------------------------------------------------------

def prepare_output_dir(scene, out_dir: str, resume: bool) -> None:
    """Before any work: the directory exists or can be made, a file can be written there, and its disk
    has room for two checkpoints and the reports (a rough bound); else InputError naming --out."""
    check_output_path("--out", out_dir, "dir")  # what cannot be made is refused before makedirs makes part of it
    try:
        os.makedirs(out_dir, exist_ok=True)
        probe = os.path.join(out_dir, f".warpdld-write-test-{os.getpid()}")
        with open(probe, "wb") as fh:
            fh.write(b"\0" * 4096)
            fh.flush()
            os.fsync(fh.fileno())
        os.remove(probe)
    except OSError as e:
        raise InputError("--out", out_dir, f"a directory warpdld can write to ({e.strerror or e})") from None
    particles = scene.fluid.number_density_per_um3 * math.prod(scene.box_um) * 1.3  # + walls
    need = int(3 * particles * _CHECKPOINT_BYTES_PER_PARTICLE) + _MIN_FREE_BYTES
    free = shutil.disk_usage(out_dir).free
    if free < need:
        raise InputError("--out", out_dir, f"a directory on a disk with at least {need / 2**20:.0f} MiB free "
                         f"(it has {free / 2**20:.0f} MiB)")
    if resume and not os.path.exists(os.path.join(out_dir, CHECKPOINT_NAME)):
        raise InputError("--resume", out_dir, f"a directory holding {CHECKPOINT_NAME}")


def _missing_levels(path: str) -> list[str]:
    """The levels of ``path`` that do not exist yet (what ``os.makedirs`` would create), deepest first."""
    levels, path = [], os.path.abspath(path)
    while not os.path.exists(path):
        levels.append(path)
        path = os.path.dirname(path)
    return levels


def _remove_empty(levels: list[str]) -> None:
    """Remove created directory levels, deepest first, while they are empty (another run may have put
    something into a shared parent such as runs/ since)."""
    for d in levels:
        try:
            os.rmdir(d)
        except OSError:
            return


def load_resume(scene, out_dir: str) -> tuple[dict, dict]:
    """(arrays, meta) of ``out_dir``'s checkpoint, after checking that it belongs to ``scene`` and that
    the output file can be continued: nothing in ``out_dir`` is touched before these pass."""
    ckpt_path = os.path.join(out_dir, CHECKPOINT_NAME)
    arrays, ck = load_checkpoint(ckpt_path)
    if not isinstance(ck, dict) or _resume_key(ck.get("config", {})) != _resume_key(scene_to_dict(scene)):
        raise InputError("--resume", out_dir, "a checkpoint of this scene (only run.steps, run.time_s, "
                         "run.rows, run.verdict, run.stall_timeout_s and run.checkpoint_interval may change)")
    from .flow_prerun import needs_prerun

    if needs_prerun(scene) and ck.get("flow_prerun") is None:
        raise InputError("--resume", out_dir, "a checkpoint holding the flow pre-run's numbers (written by an "
                         "older warpdld?)")
    # H5Writer.resume opens it for appending, which would create a missing one
    check_output_file(os.path.join(out_dir, scene.output.h5_name), "output file")
    return arrays, ck


def _json_log(out_dir: str):
    path = os.path.join(out_dir, LOG_NAME)

    def log(record: dict):
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"t": round(time.time(), 3), **record}, default=_jsonable) + "\n")
    return log


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    raise TypeError(type(v).__name__)


def _internal_error(e: BaseException, out_dir: str) -> RunError:
    """RunError (exit 3) for an unexpected exception, its traceback in ``out_dir/error.log``."""
    text = "".join(traceback.format_exception(type(e), e, e.__traceback__))
    path = os.path.join(out_dir, ERROR_LOG_NAME)
    try:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} warpdld {__version__}\n{text}\n")
    except OSError:
        import tempfile

        fd, path = tempfile.mkstemp(prefix="warpdld-error-", suffix=".log")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
    first = str(e).splitlines()[0] if str(e) else ""
    return RunError(f"internal error: {type(e).__name__}: {first} (traceback in {path})", exit_code=3, log_path=path)


_DISK_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO)


# ---- the job -----------------------------------------------------------------------------------------

def run_scene(scene, out_dir: str, device: str, resume: bool, *, flow_cache: str | None = None) -> int:
    """Run ``scene`` on ``device`` into ``out_dir``; see the module docstring. ``flow_cache``: the
    directory of developed flow-only states (default ``warpdld.flow_prerun.default_cache_dir()``),
    shared by the runs of a sweep. Returns the exit code."""
    if scene.output.usd and not {"cell", "particles"} & set(scene.output.fields):
        raise InputError("output.usd", True, "false, or output.fields with `cell` or `particles` (what the "
                         "USD trajectory is made of)")
    if scene.output.usd and "particles" not in scene.output.fields and not scene.cells.count:
        raise InputError("output.usd", True, "false, or output.fields with `particles` (a flow-only scene "
                         "has no cell to export)")
    from .builder import check_scene
    from .flow_prerun import default_cache_dir, needs_prerun

    check_scene(scene)
    if needs_prerun(scene) and not resume:
        check_output_path("--flow-cache", flow_cache or default_cache_dir(), "dir")
    created = _missing_levels(out_dir)
    try:
        prepare_output_dir(scene, out_dir, resume)
        resumed = load_resume(scene, out_dir) if resume else None
        print(f"warpdld {__version__} on {device}: {scene.source}", flush=True)  # after the input checks
        return _run_job(scene, out_dir, device, resumed, flow_cache, _json_log(out_dir))
    except InputError:
        # bad input found during setup (e.g. Re of the pre-run's flow): remove what this call created
        if created:
            shutil.rmtree(created[0], ignore_errors=True)
            _remove_empty(created[1:])
        raise
    except (RunError, KeyboardInterrupt):
        raise
    except OSError as e:
        if e.errno in _DISK_ERRORS:
            raise RunError(f"cannot write the output in {out_dir} ({e.strerror}); the last checkpoint is "
                           "intact: make room and continue with --resume", exit_code=2) from None
        raise _internal_error(e, out_dir) from None
    except Exception as e:  # noqa: BLE001 (one line and exit 3; the traceback goes to error.log)
        raise _internal_error(e, out_dir) from None


def _stage(text: str):
    print(f"  [{time.strftime('%H:%M:%S')}] {text}", flush=True)


def _run_job(scene, out_dir, device, resumed, flow_cache, log) -> int:
    """The run; ``resumed``: :func:`load_resume`'s (arrays, meta), or None for a new run."""
    from .analysis.dld_cell import scene_rows_target, verdict
    from .builder import MA_LIMIT, RE_LIMIT, build_run, make_simulation
    from .flow_prerun import develop_flow, needs_prerun

    h5_path = os.path.join(out_dir, scene.output.h5_name)
    ckpt_path = os.path.join(out_dir, CHECKPOINT_NAME)
    resume = resumed is not None
    arrays, ck = resumed or (None, None)
    dev = flow_info = None
    if needs_prerun(scene):
        if resume:
            flow_info = ck["flow_prerun"]
        else:
            _stage("flow-only pre-run: developing the flow without the cell (u_max, U_ave for Ca)")
            dev = develop_flow(scene, device, flow_cache, log=_stage)
            flow_info = dev.info()
    _stage("building the fluid and walls" + (" and the cell" if scene.cells.count else "")
           + (" (relaxed shape), placed into the developed flow" if flow_info is not None and scene.cells.count else ""))
    model, state, walls, meta = build_run(scene, device, dev, flow_info)
    cells = meta["cells"]
    params, units = meta["params"], meta["units"]
    derived = derived_numbers(scene, meta, flow_info)
    for line in format_derived(derived):
        print(line, flush=True)
    if not scene.run.force:
        if derived["Re"] >= RE_LIMIT:
            raise InputError("run.force", False, f"true to start with Re = {derived['Re']:.3g} >= {RE_LIMIT}")
        if derived["Ma"] >= MA_LIMIT:
            raise InputError("run.force", False, f"true to start with Ma = {derived['Ma']:.3g} >= {MA_LIMIT}")
    g = scene.geometry
    judged = g.kind == "dld" and cells is not None and g.row_shift_um > 0.0
    rows_target = scene_rows_target(scene) if judged else 0
    total = run_length(scene, derived["dt_s"])

    _stage("compiling kernels and building the neighbour list")
    sim = make_simulation(scene, device, model, state, walls, meta, developed=flow_info is not None)
    sampler, gap_sampler = sim.samplers.get("sampler"), sim.samplers.get("gap_sampler")
    track = np.zeros((0, 3))  # (time [s], x, y [µm]) of the cell's vertex mean, one row per report
    if resume:
        try:  # the samplers' averaging windows begin where the first run put them
            sim.load_state_dict(arrays)
        except KeyError as e:  # load_state_dict names the missing arrays
            raise InputError("--resume", out_dir, f"a checkpoint holding every array of this run ({e.args[0]}: "
                             "written by an older warpdld?)") from None
        track = arrays.get("verdict/track", track)
        writer = H5Writer.resume(h5_path, ck["step"])
        _stage(f"resumed at step {ck['step']}")
    else:
        x0 = cells.unwrapped_vertices(sim)[0] if cells is not None else None
        writer = new_output(h5_path, scene, meta, derived, flow_info, x0)
        if x0 is not None:
            track = np.array([[0.0, *x0.mean(axis=0)[:2]]])
    # after every input check of the setup: a rejected resume leaves the log as it was
    log({"event": "start", "scene": scene.source, "device": device, "resume": resume, "rows_target": rows_target,
         "steps_limit": total, "derived": derived})
    last_raw = sampler.raw() if sampler is not None else None
    # resumed, the next report's flow window begins at the last report, not at the checkpoint
    if resume and last_raw is not None and "report_window/sums" in arrays:
        last_raw = (arrays["report_window/sums"], int(ck["report_window_samples"]))

    interval, ck_every = scene.output.interval, scene.run.checkpoint_interval or sys.maxsize
    t0, step0 = time.perf_counter(), sim.step_count
    rows0 = None
    cell_radius = scene.cell_radius_um if cells is not None else None
    tty = sys.stdout.isatty()

    def checkpoint_now():
        a = sim.state_dict()
        if last_raw is not None:  # the flow sums at the last report, where the next report's window starts
            a["report_window/sums"] = last_raw[0]
        if cells is not None:
            a["verdict/track"] = track
        m = {"step": sim.step_count, "seed": scene.run.seed, "config": scene_to_dict(scene),
             "report_window_samples": last_raw[1] if last_raw is not None else 0,
             "warpdld_version": __version__, "device": device,
             **({"flow_prerun": flow_info} if flow_info is not None else {})}
        return a, m

    watchdog = _Watchdog(ckpt_path, scene.run.stall_timeout_s, log)
    watchdog.good(sim.step_count, *checkpoint_now())
    decision = None
    try:
        with writer, _Stop() as stop:
            while (total is None or sim.step_count < total) and stop.signal is None:
                s = sim.step_count
                nxt = min(total or sys.maxsize, (s // interval + 1) * interval, (s // ck_every + 1) * ck_every)
                grown = len(sim.list_growths)
                sim.run(nxt - s)
                s = sim.step_count
                for growth in sim.list_growths[grown:]:
                    log({"event": "list_capacity", **growth})
                reported = s % interval == 0 or s == total
                if reported:
                    problem = health_problem(sim, cell_radius)
                    if problem is not None:
                        watchdog.fail(problem, s)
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
                            writer.append("fields/flow_field", s,
                                          units={"velocity_um_s": "µm/s", "density_per_um3": "µm⁻³"},
                                          velocity_um_s=(f.velocity * units.velocity_m_s * 1e6).astype(np.float32),
                                          density_per_um3=f.density.astype(np.float32))
                    writer.flush()
                    progress = {"event": "report", "step": s, "time_s": s * derived["dt_s"],
                                "steps_per_s": (s - step0) / max(time.perf_counter() - t0, 1e-9)}
                    if row is not None:
                        progress.update(temperature_kT=row["temperature_kT"], mean_vx_um_s=row["mean_vx_um_s"])
                    if cells is not None:
                        track = np.vstack([track, [s * derived["dt_s"], *cell_vertices.mean(axis=0)[:2]]])
                        progress.update(track_progress(track))
                    if judged:
                        decision = verdict(track[:, 1], track[:, 2], meta["geometry"].post_centre_um, g.spacing_um,
                                           g.row_shift_um, rows_target, zigzag_periods=1 if scene.run.verdict else 0)
                        travelled = (track[-1, 1] - track[0, 1]) / g.spacing_um
                        rows0 = travelled if rows0 is None else rows0
                        rate = (travelled - rows0) / max(time.perf_counter() - t0, 1e-9)
                        progress.update(verdict_progress(decision),
                                        eta_s=(rows_target - travelled) / rate if rate > 0 else None)
                    elif total is not None:
                        progress["eta_s"] = (total - s) / max(progress["steps_per_s"], 1e-9)
                    log(progress)
                    _print_progress(progress, total, tty)
                    watchdog.good(s, *checkpoint_now())
                done = decision is not None and decision.decided
                if s % ck_every == 0 or s == total or done:
                    save_checkpoint(ckpt_path, *checkpoint_now())
                if done:
                    break
            if tty:
                print(flush=True)
            if stop.signal is not None:
                save_checkpoint(ckpt_path, *checkpoint_now())
                print(f"stopped by signal {stop.signal} at step {sim.step_count}; checkpoint written, "
                      f"continue with --resume", file=sys.stderr, flush=True)
                return 128 + int(stop.signal)
            if sampler is not None and sampler.raw()[1] > 0:
                from .flow_prerun import flow_analysis

                summary = flow_analysis(scene, sampler, gap_sampler, meta)
                writer.write_attrs("analysis", **summary)
                print("flow: " + json.dumps(summary), flush=True)
            elif sampler is not None:  # asked for, but the run ended before its time average began
                print(f"flow field: none written: its time average starts at step {sampler.start_step} "
                      f"(output.flow_average_start_step; -1 = two viscous times G²ρ/η, the flow's "
                      f"development), after this run's last step {sim.step_count}; run longer or set "
                      f"output.flow_average_start_step", flush=True)
            if cells is not None:
                summary = write_cell_summary(writer, scene, meta, cells.triangles, track, decision, derived)
                print(_format_summary(summary), flush=True)
                log({"event": "end", "step": sim.step_count, "summary": summary})
    finally:
        watchdog.close()
    if scene.output.usd:
        from .io.usd import export_usd

        export_usd(h5_path, os.path.join(out_dir, "trajectory.usda"),
                   "cell" if cells is not None and "cell" in scene.output.fields else "particles",
                   scene.output.usd_interval or scene.output.interval)
    from .io.xdmf import write_xdmf

    write_xdmf(h5_path)  # the sidecar through which ParaView opens out.h5
    return 0


def _print_progress(p: dict, total, tty: bool):
    """One progress line per report; on a terminal it overwrites itself."""
    parts = [f"step {p['step']}" + (f"/{total}" if total is not None else ""), f"{p['steps_per_s']:.3g} steps/s"]
    if "rows" in p:
        i_d = "-" if p["I_d"] is None else f"{p['I_d']:.2f}"
        parts += [f"rows {p['rows']}/{p['rows_target']}", f"I_d {i_d}", f"mode {p['mode'] or '-'}",
                  f"lane switches {p['lane_switches']}"]
    if "temperature_kT" in p:
        parts += [f"T={p['temperature_kT']:.3f} kT", f"<vx>={p['mean_vx_um_s']:.4g} µm/s"]
    parts.append("ETA " + _duration(p.get("eta_s")) + (" (verdict)" if "rows" in p else ""))
    line = "  ".join(parts)
    if tty:
        print("\r" + line.ljust(120), end="", flush=True)
    else:
        print(line, flush=True)


def _duration(seconds) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "-"
    for unit, size in (("d", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2.0 * size:
            return f"{seconds / size:.1f} {unit}"
    return f"{seconds:.0f} s"


def _format_summary(s: dict) -> str:
    def num(key, fmt=".3g"):
        return "-" if s.get(key) is None else format(s[key], fmt)
    i_d = num("I_d") if s.get("rows_crossed", 1) else "- (no row crossed)"
    if "shear_mode" in s:  # a cell in simple shear: its motion, θ in the flow–gradient plane
        return (f"cell: motion {s['shear_mode']} ({s['shear_mode_reason']}), tank-treading "
                f"{num('shear_tank_treading_frequency_hz')} Hz, tumbling {num('shear_tumbling_frequency_hz')} Hz, "
                f"θ mean {num('theta_mean_deg')}° (flow–gradient plane), W_eff mean {num('w_eff_mean')}\n"
                "cell: " + json.dumps(s))
    return (f"cell: mode {s.get('mode') or '-'} (I_d {i_d}, verdict: {s.get('verdict_reason') or 'not decided'}) "
            f"after {num('rows_crossed', 'd') if s.get('rows_crossed') is not None else '-'} rows, "
            f"u_RBC/U_ave {num('u_rbc_over_U_ave')}, θ mean {num('theta_mean_deg')}°, W_eff mean {num('w_eff_mean')} "
            f"(b0 c0 of the paper), d_far {num('d_far_mean_um')} µm, d_close {num('d_close_mean_um')} µm\n"
            "cell: " + json.dumps(s))


def new_output(path: str, scene, meta, derived: dict, flow_info, cell_vertices=None) -> H5Writer:
    """A new out.h5 as a run starts it: the scene, units and derived numbers, the walls' meshes, the
    cell's triangles and start vertices ``cell_vertices`` [V, 3] µm (with a cell), the pre-run's
    measured flow (with one). The run job's and each batched point's (``sweep.batch_point``)."""
    writer = H5Writer(path, scene_to_dict(scene), meta["units"].as_dict(), derived)
    for name, mesh in meta["meshes"].items():
        writer.write_static(f"walls/{name}", vertices_um=np.asarray(mesh.vertices, np.float32),
                            triangles=np.asarray(mesh.faces, np.int32))
    if cell_vertices is not None:
        writer.write_static("cell", triangles=meta["cells"].triangles,
                            initial_vertices_um=np.asarray(cell_vertices, np.float32))
    if flow_info is not None:
        writer.write_attrs("analysis", **{f"prerun_{k}": v for k, v in flow_info["measured"].items()})
    return writer


def verdict_progress(decision) -> dict:
    """The verdict's fields of a report record (``log.jsonl``): rows, target, lane switches, the
    running I_d (None before the first row) and mode."""
    d = decision.displacement
    return {"rows": decision.rows, "rows_target": decision.rows_target, "lane_switches": decision.lane_switches,
            "I_d": float(d.i_d) if d is not None and decision.rows > 0 else None, "mode": decision.mode}


def track_progress(track) -> dict:
    """The cell's fields of a report record (``log.jsonl``) from its unwrapped centroid track [n, 3]
    (time [s], x, y [µm]): the centroid now, and its mean velocity along x since the track began, so
    that a cell that lags the flow or is held at a post shows in the log long before its verdict."""
    from .analysis.dld_cell import mean_x_speed

    return {"x_um": float(track[-1][1]), "y_um": float(track[-1][2]), "u_rbc_um_s": mean_x_speed(track)}


def write_cell_summary(writer: H5Writer, scene, meta, triangles, track, decision, derived) -> dict:
    """The cell's summary (``_cell_analysis`` over the file's frames) stored as ``/analysis`` ``cell_*``;
    returned."""
    frames = writer.read("fields/cell") if "cell" in scene.output.fields else {}
    summary = _cell_analysis(scene, meta, frames.get("vertices_um"), triangles, track, decision, derived,
                             frame_steps=frames.get("step"))
    writer.write_attrs("analysis", **{f"cell_{k}": v for k, v in summary.items() if v is not None})
    return summary


def _cell_analysis(scene, meta, vertices, triangles, track, decision, derived, frame_steps=None) -> dict:
    """The cell's summary: the verdict (mode, rows crossed, lane switches, why it ended), I_d,
    u_RBC/U_ave (u_RBC the mean x speed of the cell over the run, U_ave the pre-run's), and over the
    stored frames (``warpdld.analysis.dld_cell.summarise``) shape and orientation statistics with
    W_eff = bc/(b0 c0) normalised by the paper's rest semi-axes (4.277, 4.272, 1.442 µm), and d_far,
    d_close at the post top. In simple shear (the ``shear`` drive: flow x, gradient z) θ is taken in
    the flow–gradient plane, and ``shear_*`` give the motion (TU, TT or undecided) and the tumbling
    and tank-treading frequencies over the second half of the frames
    (``warpdld.analysis.tank_treading``)."""
    from .analysis.dld_cell import (PAPER_REST_SEMI_AXES_UM, cell_dynamics, displacement_index, mean_x_speed,
                                    post_distances, summarise)
    from .analysis.tank_treading import to_shear_frame

    g = scene.geometry
    out = {}
    shear = scene.flow.drive == "shear"
    if vertices is not None:
        x = np.asarray(vertices, np.float64)
        frame = to_shear_frame(x) if shear else x
        dynamics = cell_dynamics(frame, triangles, rest_semi_axes=PAPER_REST_SEMI_AXES_UM)
        displacement = posts = None
        if g.kind == "dld" and len(x) >= 2:
            c = dynamics.centroid
            if c[-1, 0] > c[0, 0] and g.row_shift_um > 0.0:  # I_d needs a downstream path and a shift
                displacement = displacement_index(c[:, 0], c[:, 1], g.spacing_um, g.row_shift_um)
            posts = post_distances(x, meta["geometry"].post_centre_um, 0.5 * g.post_diameter_um, g.spacing_um,
                                   g.row_shift_um, centroids_um=c)
        out = summarise(displacement, dynamics, posts)
        if shear and frame_steps is not None and len(x) >= 3:
            out.update(_shear_motion(x, triangles, np.asarray(frame_steps, np.float64) * derived["dt_s"]))
    elif decision is not None and decision.displacement is not None:
        d = decision.displacement
        out = {"I_d": d.i_d, "l_ave_um": d.l_ave_um, "rows": d.rows, "enough_rows": d.enough_rows}
    if decision is not None:
        out.update(mode=decision.mode, verdict_decided=decision.decided, verdict_reason=decision.reason or None,
                   rows_crossed=decision.rows, rows_target=decision.rows_target, lane_switches=decision.lane_switches)
        if decision.rows == 0:  # I_d and l_ave are mean shifts per row: none before the first row is crossed
            out["I_d"] = out["l_ave_um"] = None
    u_rbc = mean_x_speed(track)
    if u_rbc is not None:
        out["u_rbc_um_s"] = u_rbc
        if derived.get("flow_measured") and derived["U_ave_um_s"] > 0:
            out["u_rbc_over_U_ave"] = float(u_rbc / derived["U_ave_um_s"])
    return out


def _shear_motion(x, triangles, time_s) -> dict:
    """``shear_*`` summary keys: the cell's motion in simple shear over the second half of the frames."""
    from .analysis.tank_treading import classify, shear_dynamics

    try:
        m = classify(shear_dynamics(x, triangles, time_s), window_start_s=float(time_s[len(time_s) // 2]))
    except ValueError as e:  # too few frames, or a membrane phase that cannot be followed
        return {"shear_mode": "undecided", "shear_mode_reason": str(e)}
    return {"shear_mode": m.mode, "shear_mode_reason": m.reason,
            "shear_tank_treading_frequency_hz": m.tank_treading_frequency_hz,
            "shear_tank_treading_frequency_error_hz": m.tank_treading_frequency_error_hz,
            "shear_tumbling_frequency_hz": m.tumbling_frequency_hz,
            "shear_tumbling_frequency_error_hz": m.tumbling_frequency_error_hz}


def _resume_key(config: dict) -> dict:
    """What must match between a checkpoint and the scene that resumes it."""
    c = {k: v for k, v in config.items() if k not in ("source", "overrides")}
    c["run"] = {k: v for k, v in c.get("run", {}).items()
                if k not in ("steps", "time_s", "rows", "verdict", "stall_timeout_s", "checkpoint_interval")}
    cells = dict(c.get("cells", {}))
    if cells.get("viscosity_ratio", 1.0) == 1.0:  # no cytosol contrast: its mass mode changes nothing
        cells.pop("cytosol_mass", None)
    c["cells"] = cells
    return c
