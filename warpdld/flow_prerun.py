"""The flow-only pre-run: the flow a cell is put into, and the scales the paper takes from it.

The paper defines its capillary number with "u_max [...] the maximal value in the parabolic velocity
profile captured from simulations without RBCs" (section II.C) and normalises the cell's speed by the
average flow velocity U_ave. So before a cell run (a cell and a body-force drive in a ``dld`` or
``plates`` geometry) the run job develops the same geometry and fluid without the cell
(:func:`develop_flow`), measures u_max in the gap and U_ave, scales the body force by
target/measured when u_max misses ``flow.target_umax_um_s`` by more than 5 % (Stokes flow is linear
in the drive) and develops further, and then appends the cell to that developed fluid
(:func:`warpdld.driver.run_scene`).

Length (``flow.prerun_steps``; 0 = :func:`default_prerun_steps`, six viscous times G²ρ/η): the first
two thirds develop the flow, the last third is averaged. The flow counts as settled when the two
halves of that window give u_max within 2.5 %. When u_max misses the target by more than 5 %, and
the window has settled or the miss is more than :data:`MISS_OVER_DRIFT` times the drift between its
halves (a miss that no transient of that size explains: the paper's cell developed u_max = 494 µm/s
against 1000 with a 7 % drift on an H100 in session 24, and was left at half its Ca's flow rate), the
body force is scaled by target/measured (never an explicit ``flow.body_force_pN``, which is the
user's drive) and a further round develops and averages one third each (at most :data:`MAX_ROUNDS`
rounds in all). A smaller miss while the flow still drifts is not rescaled (it would chase a
transient). A pre-run that ends unsettled or off target says so, and its numbers are used as
measured.

The developed state is a reusable artefact: a directory of checkpoint files (``warpdld.io.checkpoint``
format, written atomically), one per :func:`cache_key` — a hash of everything that shapes the flow:
the geometry (row shift included), the fluid section, the drive, the resolved SDPD parameters (dt
and the viscosity contrast's friction factor included), the wall method, the pre-run length and
:data:`STATE_FORMAT`. The run's seed, the cell and the capillary number are not in it, so a sweep
over Ca (or over seeds) at one Δλ develops the flow once; runs sharing the directory take a lock per
key, so the first develops and the others wait for it and load. The pre-run always uses
:data:`PRERUN_SEED`. Default directory: :func:`default_cache_dir`.
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import math
import os

import numpy as np

from .disk_cache import cache_root
from .fluid import CYTOSOL_MASS

#: Seed of the pre-run's fluid block, velocities and noise (the cache is independent of run.seed).
PRERUN_SEED = 7001
#: Version of what a cache file holds; bump it when the arrays or their meaning change.
STATE_FORMAT = 3  # 2: the first half kick sees every force term; samplers sampled in CUDA graphs; 3: rescale rule
#: Relative miss of u_max that triggers a body-force rescale and another round.
UMAX_TOLERANCE = 0.05
MAX_ROUNDS = 3
#: A miss of u_max this many times the drift between the window's halves is rescaled even while drifting.
MISS_OVER_DRIFT = 3.0
_SAMPLE_INTERVAL = 10  # steps between flow samples (as the run job's samplers)


def needs_prerun(scene) -> bool:
    """A cell in a body-force driven dld or plates flow."""
    return bool(scene.cells.count) and scene.flow.drive == "body_force" and scene.geometry.kind in ("dld", "plates")


def default_cache_dir() -> str:
    """``$WARPDLD_CACHE/flows`` (default ``~/.cache/warpdld/flows``), beside the builder's blocks."""
    return os.path.join(cache_root(), "flows")


def flow_only_scene(scene):
    """The scene at the pre-run's seed (build it with ``cells=False``: the cell still sets dt, through its
    coupling's friction and, with ``cells.cytosol_mass = "solvent"``, its contrast, so the pre-run steps
    like the cell run)."""
    return dataclasses.replace(scene, run=dataclasses.replace(scene.run, seed=PRERUN_SEED))


def default_prerun_steps(report: dict) -> int:
    """Six viscous times G²ρ/η (``report`` of :func:`warpdld.fluid.choose_parameters`): the run job's
    own averaging starts after two, and the full-size stream-width rows developed ≈ 7 (52 000
    steps, docs/validation.md)."""
    return int(math.ceil(6.0 * report["steps_per_viscous_time_G2_over_nu"]))


def prerun_steps(scene, report: dict) -> int:
    return scene.flow.prerun_steps or default_prerun_steps(report)


CACHE_KEY_SKIN_UM = 0.2


def cache_key(scene, params, report: dict) -> tuple[str, dict]:
    """(hex key, the data hashed) of the developed flow of ``scene`` (module docstring)."""
    from .walls import WallSettings

    f = scene.flow
    # the flow-only run has no cytosol: the contrast enters only through dt, which stays in the key, so
    # the points of one Δλ share the pre-run across C (with the "matched" cytosol mass dt does not depend on C)
    params = dataclasses.replace(params, inner_viscosity_ratio=1.0, cytosol_mass=CYTOSOL_MASS)
    # the Verlet skin is a speed choice (the list is exact within the cutoff at any skin): keyed as the
    # 0.2 µm of the flows developed before session 26 made 0.1 the default, so they stay valid
    params = dataclasses.replace(params, skin=CACHE_KEY_SKIN_UM)
    data = {"format": STATE_FORMAT, "geometry": _plain(scene.geometry), "fluid": _plain(scene.fluid),
            "drive": {"drive": f.drive, "body_force_pN": f.body_force_pN, "target_umax_um_s": f.target_umax_um_s,
                      "zero_lateral_flux": f.zero_lateral_flux},
            "params": dataclasses.asdict(params), "walls": dataclasses.asdict(WallSettings()),
            "steps": prerun_steps(scene, report), "seed": PRERUN_SEED}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:24], data


def _plain(section) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(section).items()}


@dataclasses.dataclass
class DevelopedFlow:
    """The developed flow-only state and what was measured in it.

    Attributes:
        arrays: checkpoint arrays of the flow-only simulation (``state/*``, ``model/*``, ``walls/*``,
            ``neighbour_x_ref``, ``seeds``; ``Simulation.state_dict``).
        measured: the last round's flow summary (``warpdld.analysis.flow.flow_summary`` keys, plus
            ``u_max_um_s``, ``U_ave_um_s``), floats.
        body_force: the final F_x per fluid particle [k_BT/µm].
        rounds: per round: steps, body_force_pN, u_max_um_s, U_ave_um_s.
        steps: steps developed in all.
        key: :func:`cache_key`; path: the cache file; loaded: True if it came from the cache.
    """

    arrays: dict
    measured: dict
    body_force: float
    rounds: list
    steps: int
    key: str
    path: str
    loaded: bool = False

    def info(self) -> dict:
        """JSON-ready summary for the output file and the checkpoint (everything but the arrays)."""
        return {"measured": self.measured, "body_force": self.body_force, "rounds": self.rounds,
                "steps": self.steps, "key": self.key, "path": self.path, "loaded": self.loaded}


def develop_flow(scene, device, cache_dir: str | None = None, log=print) -> DevelopedFlow:
    """The developed flow-only state of ``scene``'s geometry and drive: loaded from ``cache_dir``
    (default :func:`default_cache_dir`) or developed and stored there (module docstring)."""
    from .builder import fluid_parameters, step_parameters
    from .io.checkpoint import load_checkpoint

    flow_scene = flow_only_scene(scene)
    params, units, report = fluid_parameters(flow_scene)
    key, key_data = cache_key(scene, step_parameters(flow_scene, params, units, report), report)
    cache_dir = cache_dir or default_cache_dir()
    path = os.path.join(cache_dir, f"flow_{key}.ckpt")
    os.makedirs(cache_dir, exist_ok=True)
    # runs of a sweep sharing the cache: the first develops the flow, the others wait and load it
    with open(os.path.join(cache_dir, f"flow_{key}.lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if os.path.isfile(path):
                arrays, info = load_checkpoint(path)
                log(f"  flow-only pre-run loaded from {path}")
                return DevelopedFlow(arrays, info["measured"], float(info["body_force"]), info["rounds"],
                                     int(info["steps"]), key, path, loaded=True)
            return _develop(scene, flow_scene, device, key, key_data, path, log)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _develop(scene, flow_scene, device, key, key_data, path, log) -> DevelopedFlow:
    from .builder import build
    from .io.checkpoint import save_checkpoint
    from .simulation import Simulation

    model, state, walls, meta = build(flow_scene, device, cells=False)
    params, units, report = meta["params"], meta["units"], meta["report"]
    sim = Simulation(model, state, params, device=device, seed=PRERUN_SEED, walls=walls, meta=meta)
    total = prerun_steps(scene, report)
    third = max(1, total // 3)
    target = scene.flow.target_umax_um_s
    rounds, develop = [], total - third
    force = meta["body_force"]
    for k in range(MAX_ROUNDS):
        sim.run(develop)
        start = sim.step_count
        sampler = flow_sampler(scene, walls, meta, start_step=start)
        gap = walls.gap_sampler(_SAMPLE_INTERVAL, start_step=start) if scene.geometry.kind == "dld" else None
        for name, one in (("sampler", sampler), ("gap_sampler", gap)):
            if one is not None:
                sim.add_sampler(name, one)
        sim.run(third // 2)
        middle = [one.raw() if one is not None else None for one in (sampler, gap)]
        sim.run(third - third // 2)
        measured = flow_analysis(scene, sampler, gap, meta)
        halves = [flow_analysis(scene, sampler, gap, meta, raws=r) for r in
                  (middle, [_minus(one.raw(), m) if one is not None else None for one, m in zip((sampler, gap), middle)])]
        sim.remove_samplers()  # the next round (and the cache) carries no samplers
        # the flow has settled when both halves of the window give the same u_max
        drift = halves[1]["u_max_um_s"] / halves[0]["u_max_um_s"] - 1.0 if halves[0]["u_max_um_s"] > 0 else math.inf
        settled = abs(drift) <= 0.5 * UMAX_TOLERANCE
        rounds.append({"steps": sim.step_count, "body_force_pN": force * units.force_N * 1e12,
                       "u_max_um_s": measured["u_max_um_s"], "U_ave_um_s": measured["U_ave_um_s"],
                       "u_max_drift": drift, "settled": settled})
        log(f"  flow-only pre-run round {k + 1}: {sim.step_count} steps, body force "
            f"{rounds[-1]['body_force_pN']:.4g} pN, u_max {measured['u_max_um_s']:.4g} µm/s "
            f"(target {target:.4g}), U_ave {measured['U_ave_um_s']:.4g} µm/s, u_max drift over the window "
            f"{100 * drift:+.1f} %" + ("" if settled else " (still developing)"))
        miss = measured["u_max_um_s"] / target - 1.0
        # a small miss while drifting: a rescale would chase a transient (the warning below says so);
        # an explicit flow.body_force_pN is the user's drive, never rescaled
        beyond_transient = settled or abs(miss) > MISS_OVER_DRIFT * abs(drift)
        if (not beyond_transient or abs(miss) <= UMAX_TOLERANCE or scene.flow.body_force_pN > 0.0
                or k == MAX_ROUNDS - 1):
            break
        develop = third
        scale = target / measured["u_max_um_s"]
        f = sim.model.replica_body_force.numpy()
        f[:, 0] *= scale
        sim.model.replica_body_force.assign(f)
        force *= scale
    last = rounds[-1]
    problems = ([] if last["settled"] else ["still developing"]) + (
        [f"u_max {last['u_max_um_s']:.4g} µm/s off the target {target:.4g}"]
        if abs(last["u_max_um_s"] / target - 1.0) > UMAX_TOLERANCE and scene.flow.body_force_pN == 0.0 else [])
    if problems:
        log(f"  warning: the flow-only pre-run ended {' and '.join(problems)}; its numbers are used as measured "
            "(a longer flow.prerun_steps settles it)")
    dev = DevelopedFlow(sim.state_dict(), measured, float(force), rounds, sim.step_count, key, path)
    save_checkpoint(path, dev.arrays, {**dev.info(), "key_data": key_data})
    log(f"  flow-only pre-run stored in {path}")
    return dev


def flow_sampler(scene, walls, meta, start_step: int):
    """Grid over the whole cell (bins of output.flow_grid_um) sampled every 10 steps."""
    from .walls import FlowSampler

    lx, ly, lz = meta["geometry"].cell_um
    b = scene.output.flow_grid_um
    dims = [max(1, int(round(L / b))) for L in (lx, ly, lz)]
    return FlowSampler(walls, (0.0, 0.0, 0.0), (lx / dims[0], ly / dims[1], lz / dims[2]), dims,
                       _SAMPLE_INTERVAL, start_step=start_step)


def _minus(raw, earlier):
    return raw[0] - earlier[0], raw[1] - earlier[1]


def flow_analysis(scene, sampler, gap_sampler, meta, raws=None) -> dict:
    """Flow summary of the time-averaged field (``warpdld.analysis.flow.flow_summary``): u_max (the
    maximum of the gap's mid-plane profile for dld, docs/cells.md), U_ave (the mean u_x of the
    fluid over the whole cell), flux, Re = ρGu_max/η, Ma = u_max/c_s, the mean-flow angle and, for
    dld, β and 2β beside Inglis' estimate; velocities also in µm/s. ``raws``: (sampler, gap sampler)
    sums of a window (``FlowSampler.raw`` differences) instead of everything sampled."""
    from .analysis.flow import flow_summary, gap_profile

    params, units = meta["params"], meta["units"]
    geometry = meta["geometry"]
    raw, gap_raw = raws if raws is not None else (sampler.raw(), gap_sampler.raw() if gap_sampler is not None else None)
    field = sampler.field(raw=raw)
    g = scene.geometry
    gap = g.gap_um if g.kind == "dld" else scene.box_um[2]
    profile = gap_profile(gap_sampler.field(raw=gap_raw)) if gap_raw is not None and gap_raw[1] else None
    out = flow_summary(field, geometry.fluid_volume_um3(), geometry.cell_um[0], mass=params.mass,
                       number_density=params.number_density, viscosity=params.eta,
                       sound_speed=params.sound_speed, gap_um=gap, gap=profile,
                       row_shift_um=g.row_shift_um if g.kind == "dld" else 0.0)
    out["u_max_um_s"] = out["u_max"] * units.velocity_m_s * 1e6
    out["U_ave_um_s"] = out["U_ave"] * units.velocity_m_s * 1e6
    out["samples"] = int(field.samples)
    return {k: float(v) for k, v in out.items()}


#: Walls arrays that accumulate over the current sampling window (cleared when it closes)
_WALL_WINDOW_SUMS = ("wall_bin_sums", "wall_density_counts", "samples", "drive_sums", "pressure_sums")


def load_into(dev: DevelopedFlow, model, state, walls) -> None:
    """Put the developed flow into a freshly built flow-only Model, State and Walls of the same
    scene (same particle count), with the step counter back at 0: the cell run counts its own steps
    (its noise, at run.seed, is independent of the pre-run's), and the walls' sampling windows, which
    the step counter times, start empty (the controllers and adaptive forces carry over)."""
    a = dev.arrays
    data = {k[len("state/"):]: v for k, v in a.items() if k.startswith("state/")}
    data["step_counter"] = np.zeros_like(data["step_counter"])
    state.assign(data)
    for k, v in a.items():
        if k.startswith("model/"):
            getattr(model, k[len("model/"):]).assign(v)
        elif k.startswith("walls/"):
            getattr(walls, k[len("walls/"):]).assign(v)
    for window in _WALL_WINDOW_SUMS:
        getattr(walls, window).zero_()
