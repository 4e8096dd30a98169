"""Batched replicas: independent DLD cells advanced by one set of kernel launches on one device.

A DLD unit cell holds ~9e4 particles, too few to fill a GPU; a batch stacks R of them (each a
scene: its own Ca, row shift Δλ and seed) into one particle set. Each replica keeps everything that
makes it an independent run, so that replica r of a batch is, bit for bit, its run alone (same
device, same scene):

- its own row shift and post lattice (``Box.replica_shift``, ``kernels.walls.replica_solids``);
- its own fluid calibration (EOS reference d0 from its equilibrated block), body force from its
  flow-only pre-run, lateral controller gains, adaptive wall forces and wall pressure;
- its own cell (per-cell moduli from its Ca, ``kernels/membrane_moduli.py``), meeting only its
  replica's fluid;
- its own random numbers: pair noise keyed on the replica's seed and replica-local particle ids, the
  membrane bond noise on the replica's seed and cell-local bond ids;
- its own Verlet-list rebuilds: a replica's list and cell order are rebuilt when one of *its*
  particles has moved skin/2 (``VerletList.replica_flag``), so the order of every floating-point
  sum is that of the run alone.

- its own viscosity contrast C: the cytosol pairs' friction factor and the cytosol's coupling to the
  membrane are a per-replica row of the force pass (``Simulation.replica_contrast``), the cytosol's and
  the vertices' masses per-particle arrays (``cells.cytosol_mass = "matched"`` keeps dt that of C = 1).

What must be shared (one set of launches): the fluid's SDPD parameters other than d0 and C (η, c, dt,
the cutoff: the same fluid and flow target), the box and post geometry other than Δλ, the mesh, and the
r-RESPA substep count. With ``cells.cytosol_mass = "solvent"`` C sets dt, so there scenes that differ
in C go into separate batches. If the replicas' own substep counts differ (stiffer cells at low Ca need more),
the batch uses the largest for all: the same method at a finer inner step, and the one case where a
replica is not bitwise its run alone (``Batch.bitwise_alone`` says which).
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import warp as wp

from .errors import InputError
from .model import MODEL_PARTICLE_ARRAYS, STATE_PARTICLE_ARRAYS, make_model, make_state
from .kernels.neighbours import make_box
from .walls import device_arrays


#: Walls counters without a replica axis (diagnostics): the batch's is the replicas' sum
_SUMMED_COUNTERS = ("reflections", "_inside")


@dataclasses.dataclass
class ReplicaRun:
    """One scene's parts as built alone (``warpdld.builder.build_run``): what a batch is made of."""

    scene: object
    model: object
    state: object
    walls: object
    meta: dict
    flow_info: dict | None


def build_replica(scene, device, flow_cache: str | None = None, log=print) -> ReplicaRun:
    """The scene's fluid, walls and cell as its run alone starts them: the flow-only pre-run (loaded
    from ``flow_cache`` when developed before, so the replicas of one Δλ share it), then the cell."""
    from .builder import build_run
    from .flow_prerun import develop_flow, needs_prerun

    dev = develop_flow(scene, device, flow_cache, log=log) if needs_prerun(scene) else None
    info = dev.info() if dev is not None else None
    model, state, walls, meta = build_run(scene, device, dev, info)
    return ReplicaRun(scene, model, state, walls, meta, info)


def _same(key: str, values: list, what: str):
    first = values[0]
    for v in values[1:]:
        if v != first:
            raise InputError(key, v, f"{first} for every scene of a batch ({what})")


def _check_batchable(runs: list[ReplicaRun]):
    p0 = runs[0].meta["params"]
    for r in runs:
        s = r.scene
        if s.geometry.kind != "dld":
            raise InputError("geometry.kind", s.geometry.kind, "dld in a batch")
        if s.cells.count != 1:
            raise InputError("cells.count", s.cells.count, "1 in a batch (one cell per replica)")
        if r.model.replica_count != 1:
            raise InputError("batch", r.model.replica_count, "scenes of one replica each")
    _same("cells.cytosol_mass", [r.scene.cells.cytosol_mass for r in runs], "one way to weigh the cytosol")
    if runs[0].scene.cells.cytosol_mass != "matched":  # then C also sets dt
        _same("cells.viscosity_ratio", [r.scene.cells.viscosity_ratio for r in runs],
              'C with cells.cytosol_mass = "solvent", where C sets dt')
    own = lambda r: dataclasses.replace(r.meta["params"], density_ref=p0.density_ref,  # noqa: E731
                                        inner_viscosity_ratio=p0.inner_viscosity_ratio)
    _same("fluid", [own(r) for r in runs], "one fluid and time step; only the calibrated d0 and the contrast C "
          "may differ")
    geo = lambda r: dataclasses.replace(r.meta["geometry"], row_shift_um=0.0)  # noqa: E731
    _same("geometry", [geo(r) for r in runs], "one post and cell; only the row shift may differ")
    _same("cells.mesh", [r.scene.cells.mesh for r in runs], "one mesh")
    _same("walls.settings", [r.walls.settings for r in runs], "one wall method")
    for r in runs[1:]:
        if not np.array_equal(r.walls.layer_volume.numpy(), runs[0].walls.layer_volume.numpy()):
            raise InputError("geometry.row_shift_um", r.scene.geometry.row_shift_um,
                             "a shift whose near-wall layer volumes equal the batch's")


class Batch:
    """R replicas in one ``Simulation`` (module docstring).

    Particle layout: the fluid and wall particles of replica 0, 1, ... (contiguous blocks, each in
    its run alone's order), then the membrane vertices of cell 0, 1, ... (cell r is replica r's).

    Attributes:
        runs: the ``ReplicaRun`` of each replica; sim: the ``Simulation``; cells, walls: its parts;
        substeps: the r-RESPA count used; bitwise_alone: per replica, whether it is bitwise its
        run alone (False only where its own substep count is smaller than ``substeps``).
    """

    def __init__(self, runs: list[ReplicaRun], device):
        from .cells import CellsInFluid
        from .simulation import Simulation
        from .walls import Walls

        if not runs:
            raise InputError("batch", 0, "at least one scene")
        _check_batchable(runs)
        self.runs, self.device = runs, wp.get_device(device)
        R = len(runs)
        host = lambda a: a.numpy().copy()  # noqa: E731
        fluid_counts = [r.meta["cells"].vertex_offset for r in runs]
        nv = runs[0].meta["cells"].membrane.vertex_count
        self.fluid_first = np.concatenate([[0], np.cumsum(fluid_counts)]).astype(int)
        self.vertex_offset = int(self.fluid_first[-1])
        n = self.vertex_offset + R * nv
        parts = {}
        for name in MODEL_PARTICLE_ARRAYS + STATE_PARTICLE_ARRAYS:
            fluid, membrane = [], []
            for r, run in enumerate(runs):
                owner = run.model if hasattr(run.model, name) else run.state
                a = host(getattr(owner, name))
                if name == "particle_replica":
                    a[:] = r
                k = fluid_counts[r]
                fluid.append(a[:k])
                membrane.append(a[k:])
            parts[name] = np.concatenate(fluid + membrane)
        m0 = runs[0].model
        shifts = [r.scene.geometry.row_shift_um for r in runs]
        model = make_model(parts["particle_type"], parts["particle_mass"], parts["particle_inertia"], m0.box_lengths,
                           m0.box_periodic, shifts[0], particle_replica=parts["particle_replica"], replica_count=R,
                           device=self.device)
        model.particle_id.assign(parts["particle_id"])  # replica-local: the pair noise of the run alone
        model.box = make_box(m0.box_lengths, m0.box_periodic, replica_shift=shifts, device=self.device)
        model.replica_shifts = tuple(float(s) for s in shifts)
        model.replica_body_force.assign(np.concatenate([host(r.model.replica_body_force) for r in runs]))
        model.replica_body_force_flip.assign(np.concatenate([host(r.model.replica_body_force_flip) for r in runs]))
        state = make_state(parts["particle_x"], parts["particle_v"], parts["particle_omega"], device=self.device)
        for name in ("particle_f", "particle_torque", "particle_density"):
            getattr(state, name).assign(parts[name])

        # walls: one object over R replicas, each replica's arrays in its block
        w0 = runs[0].walls
        walls = Walls(w0.geometry, runs[0].meta["params"], R, np.concatenate([r.walls.inverse_plant_gain for r in runs]),
                      1.0, w0.zero_lateral_flux, w0.settings, self.device, plate_speed=w0.plate_speed)
        for name, a in device_arrays(walls).items():
            alone = [host(getattr(r.walls, name)) for r in runs]
            alone_shape = getattr(w0, name).shape
            if name == "replica_density_gain":
                a.assign(np.array([r.walls.density_gain for r in runs], np.float32))
            elif a.shape[0] == R * alone_shape[0] and a.shape[1:] == alone_shape[1:]:
                a.assign(np.concatenate(alone))
            elif name in _SUMMED_COUNTERS:
                a.assign(np.sum(alone, axis=0))
            elif a.shape == alone_shape:
                for other in alone[1:]:
                    if not np.array_equal(other, alone[0]):
                        raise RuntimeError(f"walls.{name} differs between replicas but has no replica axis")
                a.assign(alone[0])
            else:
                raise RuntimeError(f"walls.{name}: shape {a.shape} fits neither one nor {R} replicas")

        # cells: one per replica, its own moduli, noise keys and substep count
        c0 = runs[0].meta["cells"]
        own_substeps = [r.meta["cells"].substeps for r in runs]
        self.substeps = max(own_substeps)
        self.bitwise_alone = [s == self.substeps for s in own_substeps]
        params = runs[0].meta["params"]
        cells = CellsInFluid(c0.mesh, [r.meta["cells"].membrane.params for r in runs], params, model.box,
                             self.vertex_offset, n, self.device, cell_count=R, area0_um2=c0.area0_um2,
                             volume0_um3=c0.volume0_um3, coupling=c0.coupling_settings,
                             membrane_seed=runs[0].scene.run.seed, substeps=self.substeps,
                             cell_replica=np.arange(R))
        edges_per_cell = cells.membrane.edge_count // R
        cells.membrane.set_noise_keys([r.meta["cells"].membrane_seed for r in runs],
                                      [r * edges_per_cell for r in range(R)])
        self.cells, self.walls = cells, walls
        self.sim = Simulation(model, state, params, device=self.device, seed=[r.scene.run.seed for r in runs],
                              walls=walls, cells=cells, meta=runs[0].meta,
                              density_ref=[r.meta["params"].density_ref for r in runs],
                              viscosity_ratio=[r.meta["params"].inner_viscosity_ratio for r in runs])
        self.vertices_per_cell = c0.membrane.vertices_per_cell

    @property
    def replica_count(self) -> int:
        return len(self.runs)

    def freeze(self, r: int):
        """Stop advancing replica r (decided): its particles are no longer integrated or bounced and its
        density, pair and wall terms (reflection, adaptive forces and their sampling, controllers) are
        skipped, so the batch's step costs less; the others are unchanged, bit for bit
        (``Model.replica_active``; host write, between ``Simulation.run`` calls). Its membrane's
        outer-step forces (a thousand threads per cell) are still evaluated, unused."""
        active = self.sim.model.replica_active.numpy()
        active[r] = 0
        self.sim.model.replica_active.assign(active)

    def replica_particles(self, r: int) -> np.ndarray:
        """Batch particle indices of replica r, in the order of its run alone's arrays (fluid and
        walls as they are now, then its cell's vertices)."""
        nv = self.vertices_per_cell
        return np.concatenate([np.arange(self.fluid_first[r], self.fluid_first[r + 1]),
                               self.vertex_offset + r * nv + np.arange(nv)])

    def centroids(self) -> np.ndarray:
        """Unwrapped vertex-mean centre of each cell [R, 3] µm."""
        return self.cells.unwrapped_vertices(self.sim).mean(axis=1)


@dataclasses.dataclass
class BatchResult:
    """Per replica: the centroid track (time [s], x, y [µm]) and the verdict; steps run; wall time."""

    tracks: list
    verdicts: list
    steps: int
    wall_s: float
    decided_at_step: list


def replica_verdict(run: ReplicaRun, track: np.ndarray):
    """The run job's verdict (``analysis.dld_cell.verdict``) of one replica from its centroid track
    [n, 3] (time [s], x, y [µm]): its run.rows (0: 2n) and its run.verdict (the early zigzag rule)."""
    from .analysis.dld_cell import scene_rows_target, verdict

    g = run.scene.geometry
    return verdict(track[:, 1], track[:, 2], run.meta["geometry"].post_centre_um, g.spacing_um, g.row_shift_um,
                   scene_rows_target(run.scene), zigzag_periods=1 if run.scene.run.verdict else 0)


def run_batch(batch: Batch, max_steps: int, report_steps: int, log=print) -> BatchResult:
    """Advance the batch in blocks of ``report_steps`` until every replica has a verdict
    (``analysis.dld_cell.verdict``, the run job's rule) or ``max_steps``. A decided replica is
    frozen (``Batch.freeze``): the launches stay one set, its threads return at once."""
    sim, R = batch.sim, batch.replica_count
    dt_s = batch.runs[0].meta["params"].dt * batch.runs[0].meta["units"].time_s
    c = batch.centroids()
    tracks = [[(0.0, c[r, 0], c[r, 1])] for r in range(R)]
    verdicts = [None] * R
    decided_at = [None] * R
    start = time.perf_counter()
    steps = 0
    while steps < max_steps and any(v is None or not v.decided for v in verdicts):
        block = min(report_steps, max_steps - steps)
        sim.run(block)
        steps += block
        c = batch.centroids()
        for r, run in enumerate(batch.runs):
            if verdicts[r] is not None and verdicts[r].decided:
                continue
            tracks[r].append((steps * dt_s, c[r, 0], c[r, 1]))
            verdicts[r] = replica_verdict(run, np.asarray(tracks[r]))
            if verdicts[r].decided:
                decided_at[r] = steps
                batch.freeze(r)
        done = sum(1 for v in verdicts if v is not None and v.decided)
        log(f"  step {steps}: {done}/{R} replicas decided, "
            f"{steps / max(time.perf_counter() - start, 1e-9):.0f} steps/s")
    if not np.all(np.isfinite(sim.state.particle_x[batch.vertex_offset:].numpy())):
        raise RuntimeError(f"a non-finite membrane position in the batch by step {steps}")
    return BatchResult([np.asarray(t) for t in tracks], verdicts, steps, time.perf_counter() - start, decided_at)


def replica_summary(batch: Batch, result: BatchResult, r: int) -> dict:
    """JSON-ready summary of replica r: the verdict, I_d, rows, u_RBC/U_ave (U_ave its pre-run's)."""
    from .analysis.dld_cell import mean_x_speed

    run = batch.runs[r]
    v = result.verdicts[r]
    t = result.tracks[r]
    out = {"Ca": run.scene.flow.capillary_number, "row_shift_um": run.scene.geometry.row_shift_um,
           "seed": run.scene.run.seed, "steps": result.decided_at_step[r] or result.steps,
           "bitwise_alone": bool(batch.bitwise_alone[r]), "substeps": batch.substeps}
    if v is not None:
        d = v.displacement
        out.update(mode=v.mode, verdict_decided=v.decided, verdict_reason=v.reason or None, rows_crossed=v.rows,
                   rows_target=v.rows_target, lane_switches=v.lane_switches,
                   I_d=(float(d.i_d) if d is not None and v.rows > 0 else None))
    u = mean_x_speed(t)
    if u is not None:
        out["u_rbc_um_s"] = u
        if run.flow_info is not None and run.flow_info["measured"].get("U_ave_um_s", 0.0) > 0.0:
            out["u_rbc_over_U_ave"] = float(u / run.flow_info["measured"]["U_ave_um_s"])
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
