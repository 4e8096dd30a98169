"""The time loop: one SDPD step in one place, CUDA-graph capture of blocks of steps, checkpoints.

Step order (``Simulation.step``; bracketed phases belong to other modules and run only when
present):

1. [keep x_old for the bounce]; integrate, first half: v += ½dt a, ω += ½dt N/I, x += dt v (wrap
   fluid into the box; membrane vertices stay unwrapped)
2. [reflect fluid and membrane vertices at walls]; [bounce fluid off the moving membrane triangles]
3. rebuild the Verlet list if some particle moved more than skin/2 since the last build
   (reordering the fluid and wall particles into hash-grid cell order first)
4. density d_i and the EOS terms p_i/d_i², 1/d_i (fluid and walls)
5. SDPD pair forces and torques (fluid–fluid and fluid–wall pairs) and the fluid–membrane coupling,
   one gather pass
6. [wall forces]; [membrane forces: WLC-POW, bending, area/volume, membrane viscosity]
7. integrate, second half: v += ½dt a, ω += ½dt N/I
8. [adapt drive]; [move cells whose centre left the box back by a lattice vector]; step counter += 1

Phases 1–2 and 7 are the velocity-Verlet (DPD-VV, λ = ½) integration of the issue's "integrate →
reflect" phases, split around the force evaluation so forces see the new positions.

Rebuild decision: every step a kernel sets a device flag when max |x − x_ref| > skin/2, and
``wp.capture_if`` runs the rebuild on that flag on the host (CPU, or CUDA outside a graph). Inside
captured CUDA blocks (the default) the flag is raised early, at skin/4, and the host rebuilds between
blocks: CUDA forbids allocation nodes in conditional graph bodies (Warp issue #866) and the hash-grid
build allocates sort scratch, so an in-graph conditional rebuild (``graph_conditional=True``) fails
to instantiate with Warp 1.19 on an H100. A block is launched only when the fastest particle would
cover less than skin/4 in it; a particle can still accelerate past that guess (a wall reflection, a
noise kick), so every mutable array is copied on the device before each block, and a block in which
some particle passed skin/2 (list no longer exact) is undone and replayed uncaptured, step by step
with the exact rebuild decision. Runs are reproducible from the seed for a given block length.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from warpdld.kernels import integrate as kint
from warpdld.kernels import reorder
from warpdld.kernels.membrane_coupling import make_coefficients
from warpdld.kernels.neighbours import VerletList, cell_order, max_speed, flag_large_displacement, wrap_positions
from warpdld.kernels.sdpd_density import compute_density
from warpdld.kernels.sdpd_forces import eval_sdpd_forces
from warpdld.kernels.sdpd_smoothing import KERNEL_KINDS
from warpdld.model import MODEL_MUTABLE_ARRAYS, MODEL_PARTICLE_ARRAYS, STATE_PARTICLE_ARRAYS, Model, State


def device_arrays(obj) -> dict:
    """{attribute name: wp.array} of every device array ``obj`` holds (walls, flow samplers):
    controllers, window sums and counters alike."""
    return {k: v for k, v in vars(obj).items() if isinstance(v, wp.array)}


class Simulation:
    """SDPD fluid (plus walls and membranes from other modules) on one device.

    Args:
        model: static arrays (``warpdld.model.Model``).
        state: per-step arrays (``warpdld.model.State``), advanced in place.
        params: ``warpdld.fluid.SDPDParams``.
        device: Warp device (defaults to the model's).
        seed: seed of the pair noise; with the step counter it fixes every random number.
        cell_reorder: permute particle arrays into cell order at each list rebuild (faster on GPUs).
        graph_steps: steps per captured CUDA graph in ``run`` (0: no capture).
        cells: ``warpdld.cells.CellsInFluid`` whose membrane vertices are the particle tail (or None).
        graph_conditional: rebuild inside captured blocks by a conditional node (``wp.capture_if``);
            needs an allocation-free rebuild, which the hash grid is not (see the module docstring).
            False (default): blocks are captured without the rebuild, the flag is raised early
            (displacement > skin/4) and the host rebuilds between blocks; a block with a displacement
            > skin/2 (list no longer exact) is undone and replayed uncaptured.

    Attributes:
        walls: set by the scene builder to an object of ``warpdld.walls`` (or None).
        neighbours: the ``VerletList`` (cutoff params.cutoff, skin params.skin).
        pressure_terms: vec2 [particle_count], (p/d² [k_BT µm³], 1/d [µm³]) of the last step.
        replayed_blocks: captured blocks undone and replayed uncaptured (displacement > skin/2).
        uncaptured_blocks: blocks run step by step because the fastest particle could have covered
            skin/4 within one (the speed guard); many of them mean a run far slower than captured.
    """

    def __init__(self, model: Model, state: State, params, device=None, seed: int = 0,
                 cell_reorder: bool = True, graph_steps: int = 20, graph_conditional: bool = False,
                 cells=None):
        self.model, self.state, self.params = model, state, params
        self.device = wp.get_device(device if device is not None else model.device)
        self.seed = int(seed)
        self.cell_reorder = bool(cell_reorder)
        self.graph_steps = int(graph_steps) if self.device.is_cuda else 0
        self.graph_conditional = bool(graph_conditional)
        self._violation = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._max_speed = wp.zeros(1, dtype=wp.float32, device=self.device)
        # steps 0 .. graph_warmup_steps - 1 of a run are never captured: the fresh packing's forces can
        # accelerate particles within a block beyond what the speed guard, taken before it, foresees;
        # tied to the absolute step, so a resumed run makes the same choice as an uninterrupted one
        self.graph_warmup_steps = 400
        self.walls = None
        self.cells = cells
        self.coefficients = params.coefficients(self.seed)
        n = model.particle_count
        # membrane vertices: the particle tail from membrane_first on (none: membrane_first = n)
        self.membrane_first = cells.vertex_offset if cells is not None else n
        self._coupling = cells.coupling if cells is not None else make_coefficients(0.0, params.cutoff, 1.0,
                                                                                    params.kT, params.dt)
        # the list and the reordering need every position in the box; unwrapped cells get a copy
        self._x_wrapped = wp.zeros(n, dtype=wp.vec3, device=self.device) if cells is not None else None
        self.neighbours = VerletList(n, model.box, params.cutoff, params.skin, self.device)
        self.neighbours.grid.reserve(n)
        self.pressure_terms = wp.zeros(n, dtype=wp.vec2, device=self.device)
        self._no_wall_pressure = wp.full(model.replica_count, params.reference_pressure_term, dtype=float,
                                         device=self.device)
        self._order = wp.zeros(n, dtype=wp.int32, device=self.device)
        self._scratch = {dt: wp.zeros(n, dtype=dt, device=self.device) for dt in (wp.vec3, wp.float32, wp.int32)}
        self._capturing = False
        self._graph = None
        self._block_start = None  # [(array, device copy at the block's start)]
        self.replayed_blocks = 0
        self.uncaptured_blocks = 0
        self._rebuild()
        self._compute_forces()

    # ---- the step -------------------------------------------------------------------------------
    def step(self):
        """One time step; the order is the module docstring's."""
        m, s, p = self.model, self.state, self.params
        n = m.particle_count
        if self.cells is not None:
            self.cells.save_positions(self)
        wp.launch(kint.integrate_first_half, n,
                  inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica,
                          m.replica_body_force, m.replica_body_force_flip, m.box, s.particle_f,
                          s.particle_torque, p.dt],
                  outputs=[s.particle_x, s.particle_v, s.particle_omega], device=self.device)
        if self.walls is not None:
            self.walls.reflect_at_walls(self)
        if self.cells is not None:
            self.cells.bounce_fluid(self)
        if self._capturing and not self.graph_conditional:
            nb = self.neighbours
            wp.launch(flag_large_displacement, n, inputs=[s.particle_x, nb.x_ref, nb.box, 0.25 * nb.skin],
                      outputs=[nb.rebuild_flag], device=self.device)
            wp.launch(flag_large_displacement, n, inputs=[s.particle_x, nb.x_ref, nb.box, 0.5 * nb.skin],
                      outputs=[self._violation], device=self.device)
        else:
            self.neighbours.flag_if_moved(s.particle_x)
            wp.capture_if(self.neighbours.rebuild_flag, on_true=self._rebuild)
        self._compute_forces()
        if self.walls is not None:
            self.walls.apply_wall_forces(self)
        if self.cells is not None:
            self.cells.add_membrane_forces(self)
        wp.launch(kint.integrate_second_half, n,
                  inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica,
                          m.replica_body_force, m.replica_body_force_flip, m.box, s.particle_x,
                          s.particle_f, s.particle_torque, p.dt],
                  outputs=[s.particle_v, s.particle_omega], device=self.device)
        if self.walls is not None:
            self.walls.update_drive(self)
        if self.cells is not None:
            self.cells.recentre(self)
        wp.launch(reorder.advance_counter, 1, inputs=[s.step_counter], device=self.device)

    def run(self, n_steps: int):
        """n_steps steps; on CUDA in captured blocks of ``graph_steps`` (the rest, and the first
        ``graph_warmup_steps`` steps of a run, uncaptured).

        Host-rebuild blocks (the default) are launched only while the fastest particle covers less
        than skin/4 in a block, so that with the early flag at skin/4 no particle should pass skin/2
        before the host rebuilds; otherwise (e.g. the violent first steps from a lattice) the block's
        steps run uncaptured, each with its exact rebuild decision. A block in which a particle passed
        skin/2 nevertheless is undone (device copies taken at its start) and replayed uncaptured."""
        warmup = 0
        if self.graph_steps > 0:  # the first steps of a run (forces of a fresh packing) run uncaptured
            warmup = min(n_steps, max(0, self.graph_warmup_steps - self.state.step))
        for _ in range(warmup):
            self.step()
        n_steps -= warmup
        done = 0
        if self.graph_steps > 0 and n_steps >= self.graph_steps:
            if self._graph is None:
                self._capture()
            while n_steps - done >= self.graph_steps:
                done += self.graph_steps
                if not self.graph_conditional and not self._block_is_safe():
                    self.uncaptured_blocks += 1
                    for _ in range(self.graph_steps):
                        self.step()
                    continue
                if self.neighbours.capacity != self._graph_capacity:  # list reallocated by an
                    self._capture()  # uncaptured rebuild: the graph would read the freed arrays
                if not self.graph_conditional:
                    self.save_block_start()
                wp.capture_launch(self._graph)
                if not self.graph_conditional:
                    if int(self._violation.numpy()[0]):
                        self.restore_block_start()
                        self.replayed_blocks += 1
                        for _ in range(self.graph_steps):
                            self.step()
                    elif int(self.neighbours.rebuild_flag.numpy()[0]):
                        self._rebuild()
            if self.neighbours.check_overflow():
                raise RuntimeError(
                    f"Verlet list overflow inside a captured block (capacity {self.neighbours.capacity}, "
                    f"needed {int(self.neighbours.max_count.numpy()[0])}): rerun with graph_steps=0")
        for _ in range(n_steps - done):
            self.step()

    def block_arrays(self) -> list:
        """Every device array a step without a list rebuild changes: state, the drive's body force,
        the list's flags, and the walls' and flow samplers' arrays (controllers, window sums,
        counters)."""
        arrays = [getattr(self.state, k) for k in STATE_PARTICLE_ARRAYS + ("step_counter",)]
        arrays += [self.model.replica_body_force, self.neighbours.rebuild_flag, self._violation]
        for owner in ([self.walls] + self.walls.samplers) if self.walls is not None else []:
            arrays += list(device_arrays(owner).values())
        if self.cells is not None:
            arrays += list(self.cells.mutable_arrays().values())
        return arrays

    def save_block_start(self):
        """Device copies of ``block_arrays()`` (allocated again only when that list changes, e.g. a
        sampler was added)."""
        arrays = self.block_arrays()
        if self._block_start is None or len(self._block_start) != len(arrays) or any(
                a is not saved for a, (saved, _) in zip(arrays, self._block_start)):
            self._block_start = [(a, wp.empty_like(a)) for a in arrays]
        for a, copy in self._block_start:
            wp.copy(copy, a)

    def restore_block_start(self):
        """Put back the arrays saved by ``save_block_start``."""
        for a, copy in self._block_start:
            wp.copy(a, copy)

    @property
    def step_count(self) -> int:
        return self.state.step

    # ---- phases ---------------------------------------------------------------------------------
    def _compute_forces(self):
        m, s, p = self.model, self.state, self.params
        nb = self.neighbours
        n = m.particle_count
        wall_pressure = self.walls.wall_pressure_term if self.walls is not None else self._no_wall_pressure
        wp.launch(compute_density, n,
                  inputs=[s.particle_x, m.particle_type, m.particle_replica, wall_pressure, m.box,
                          self.membrane_first, KERNEL_KINDS[p.kernel], p.cutoff,
                          p.density_ref, p.p0, p.alpha, p.b, nb.index, nb.count],
                  outputs=[s.particle_density, self.pressure_terms], device=self.device)
        wp.launch(eval_sdpd_forces, n,
                  inputs=[s.particle_x, s.particle_v, s.particle_omega, m.particle_id, m.particle_type,
                          self.pressure_terms, m.box, self.coefficients, self.membrane_first, self._coupling,
                          s.step_counter, nb.index, nb.count],
                  outputs=[s.particle_f, s.particle_torque], device=self.device)

    def _rebuild(self):
        if self.cell_reorder:
            self._reorder_by_cell()
        x = self._list_positions()
        if self._capturing:
            self.neighbours.build_in_graph(x, self.model.particle_type)
        else:
            self.neighbours.build(x, self.model.particle_type)

    def _list_positions(self) -> wp.array:
        """Positions wrapped into the box: particle_x itself, or a wrapped copy when cells (unwrapped
        membrane vertices) are present."""
        if self._x_wrapped is None:
            return self.state.particle_x
        wp.copy(self._x_wrapped, self.state.particle_x)
        wp.launch(wrap_positions, self.model.particle_count, inputs=[self.model.box, self._x_wrapped],
                  device=self.device)
        return self._x_wrapped

    def _reorder_by_cell(self):
        """Permute fluid and wall particles (indices below membrane_first) into hash-grid cell order;
        the membrane tail keeps its place (the mesh and bounce kernels index it)."""
        nb, k = self.neighbours, self.membrane_first
        nb.grid.build(self._list_positions()[:k], nb.radius)
        wp.launch(cell_order, k, inputs=[nb.grid.id], outputs=[self._order], device=self.device)
        gathers = {wp.vec3: reorder.gather_vec3, wp.float32: reorder.gather_float, wp.int32: reorder.gather_int}
        for owner, names in ((self.model, MODEL_PARTICLE_ARRAYS), (self.state, STATE_PARTICLE_ARRAYS)):
            for name in names:
                a = getattr(owner, name)
                tmp = self._scratch[a.dtype]
                wp.launch(gathers[a.dtype], k, inputs=[a, self._order], outputs=[tmp], device=self.device)
                wp.copy(a, tmp, count=k)

    def _block_is_safe(self) -> bool:
        self._max_speed.zero_()
        wp.launch(max_speed, self.model.particle_count, inputs=[self.state.particle_v],
                  outputs=[self._max_speed], device=self.device)
        reach = float(self._max_speed.numpy()[0]) * self.params.dt * self.graph_steps
        return reach < 0.25 * self.neighbours.skin

    def _capture(self):
        self._capturing = True
        try:
            with wp.ScopedCapture(device=self.device) as cap:
                for _ in range(self.graph_steps):
                    self.step()
        finally:
            self._capturing = False
        self._graph = cap.graph
        self._graph_capacity = self.neighbours.capacity

    # ---- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything a bit-exact resume needs: state, the (permuted) model arrays, the list's
        reference positions (the list is rebuilt from them, identically) and the seed."""
        d = {"state": self.state.to_numpy(), "seed": self.seed,
             "model": {k: getattr(self.model, k).numpy().copy() for k in MODEL_MUTABLE_ARRAYS},
             "neighbour_x_ref": self.neighbours.x_ref.numpy().copy()}
        if self.cells is not None:
            d["cells"] = {k: v.numpy().copy() for k, v in self.cells.mutable_arrays().items()}
        return d

    def load_state_dict(self, d: dict):
        if int(d["seed"]) != self.seed:
            raise ValueError(f"checkpoint seed {d['seed']} differs from the simulation's {self.seed}")
        self.state.assign(d["state"])
        for k in MODEL_MUTABLE_ARRAYS:
            getattr(self.model, k).assign(d["model"][k])
        if self.cells is not None:
            for k, a in self.cells.mutable_arrays().items():
                a.assign(d["cells"][k])
        x_ref = self.neighbours.x_ref
        x_ref.assign(d["neighbour_x_ref"])
        self.neighbours.build(x_ref, self.model.particle_type)

    # ---- observables ----------------------------------------------------------------------------
    def particle_arrays_in_id_order(self, *names: str) -> list[np.ndarray]:
        """Host copies of State/Model arrays indexed by particle_id (undoing the cell order)."""
        ids = self.model.particle_id.numpy()
        out = []
        for name in names:
            a = getattr(self.state, name, None)
            a = getattr(self.model, name) if a is None else a
            h = a.numpy()
            r = np.empty_like(h)
            r[ids] = h
            out.append(r)
        return out
