"""The time loop: one SDPD step in one place, CUDA-graph capture of blocks of steps, checkpoints.

Step order (``Simulation.step``; bracketed phases belong to other modules and run only when
present):

1. integrate, first half: v += ½dt a, ω += ½dt N/I, x += dt v (wrap fluid into the box; membrane
   vertices stay unwrapped) [with cells, x before the drift kept in x_old by the same pass];
   [r-RESPA: the vertices' drift replaced by ``cells.substeps`` inner steps under the membrane
   forces alone]
2. [reflect fluid and membrane vertices at walls]; [bounce fluid off the moving membrane triangles]
3. rebuild the Verlet list if some particle moved more than skin/2 since the last build
   (reordering the fluid and wall particles into the cell list's cell order first)
4. density d_i and the EOS terms p_i/d_i², 1/d_i (fluid and walls)
5. SDPD pair forces and torques (fluid–fluid and fluid–wall pairs), one gather pass; [the
   fluid–membrane coupling: its fluid side (rows with membrane entries), its vertex side (one thread
   per vertex-list entry, then a per-vertex sum in list order)]
6. [wall forces]; [membrane forces: WLC-POW, bending, area/volume, membrane viscosity]
7. integrate, second half: v += ½dt a, ω += ½dt N/I
8. [adapt drive]; [flow samplers]; [move cells whose centre left the box back by a lattice vector];
   step counter += 1

Phases 1–2 and 7 are the velocity-Verlet (DPD-VV, λ = ½) integration of the issue's "integrate →
reflect" phases, split around the force evaluation so forces see the new positions.

Rebuild decision: every step a kernel sets a device flag when max |x − x_ref| > skin/2, and
``wp.capture_if`` runs the rebuild on that flag: on the host outside a graph (CPU, or CUDA uncaptured),
as a conditional node inside captured CUDA graphs (or Warp's CPU graphs). The rebuild (cell reordering, counting-sort cell
list, Verlet list) allocates nothing and reads nothing back, so a captured block of ``graph_steps``
steps runs with no host round trip, and it makes exactly the decisions the uncaptured steps would:
a run is bitwise the same captured or not, and reproducible from its seed.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from warpdld.kernels import integrate as kint
from warpdld.kernels import reorder
from warpdld.kernels.membrane_coupling import make_coefficients
from warpdld.kernels.neighbours import VerletList, wrapped_copy
from warpdld.kernels.particle_types import NAMES as TYPE_NAMES
from warpdld.kernels.sdpd_forces import (contrast_row, fluid_membrane_forces, membrane_pair_forces, sdpd_kernels,
                                         sum_membrane_pair_forces)
from warpdld.kernels.sdpd_smoothing import KERNEL_KINDS
from warpdld.model import MODEL_MUTABLE_ARRAYS, MODEL_PARTICLE_ARRAYS, STATE_PARTICLE_ARRAYS, Model, State

#: state_dict prefixes of the simulation's own parts (a sampler may not take these names)
_PARTS = ("state", "model", "cells", "walls", "seeds", "neighbour_x_ref")


class Simulation:
    """SDPD fluid (plus walls, membranes and flow samplers from other modules) on one device: the one
    object that the run job, the sweep's batches and the writers talk to. It owns its parts, and its
    ``state_dict`` holds everything a bit-exact resume needs, each part's under its own prefix.

    Args:
        model: static arrays (``warpdld.model.Model``).
        state: per-step arrays (``warpdld.model.State``), advanced in place.
        params: ``warpdld.fluid.SDPDParams``.
        device: Warp device (defaults to the model's).
        seed: seed of the pair noise; with the step counter it fixes every random number. A batch of
            replicas gives one per replica (a sequence): replica r then draws the numbers of its
            run alone with seed[r] (its particle ids are replica-local).
        cell_reorder: permute particle arrays into cell order at each list rebuild (faster on GPUs).
        graph_steps: steps per captured graph in ``run`` (0: no capture; None: 50 on CUDA, 0 on the CPU,
            where Warp's CPU graphs (APIC) give the same results but no speed; tests use them).
        walls: ``warpdld.walls.Walls`` of the solids, near-wall forces and drive (or None).
        cells: ``warpdld.cells.CellsInFluid`` whose membrane vertices are the particle tail (or None).
        meta: the builder's facts about the scene (units, geometry, meshes, report; ``builder.build``).
        density_ref: EOS reference d0 [µm⁻³] per replica (default params.density_ref for all), and
        viscosity_ratio: the cytosol's contrast C per replica (default params.inner_viscosity_ratio for
            all): the parameters in which the fluids of a batch's replicas may differ (``warpdld.batch``).

    Attributes:
        walls, cells, meta: as given.
        samplers: {name: ``warpdld.walls.FlowSampler``} sampled at the end of each step
            (``add_sampler``).
        neighbours: the ``VerletList`` (cutoff params.cutoff, skin params.skin).
        pressure_terms: vec2 [particle_count], (p/d² [k_BT µm³], 1/d [µm³]) of the last step.
    """

    #: the ``SDPDParams.friction_scheme`` values this step integrates (DPD-VV: friction in the force pass)
    friction_schemes = ("vv",)

    def __init__(self, model: Model, state: State, params, device=None, seed: int = 0,
                 cell_reorder: bool = True, graph_steps: int | None = None, walls=None, cells=None, meta=None,
                 density_ref=None, viscosity_ratio=None):
        if params.friction_scheme not in self.friction_schemes:
            raise ValueError(f"{type(self).__name__} integrates the friction schemes {self.friction_schemes}, not "
                             f"{params.friction_scheme!r} (a fluid box: warpdld.validate.fluid.make_simulation)")
        self.model, self.state, self.params = model, state, params
        self.device = wp.get_device(device if device is not None else model.device)
        seeds = [int(v) for v in np.atleast_1d(np.asarray(seed, dtype=np.int64))]
        if len(seeds) not in (1, model.replica_count):
            raise ValueError(f"{len(seeds)} seeds for {model.replica_count} replicas: give one, or one per replica")
        self.seeds = seeds * model.replica_count if len(seeds) == 1 else seeds
        self.seed = self.seeds[0]
        self.replica_seed = wp.array(np.array([v & 0xFFFFFFFF for v in self.seeds], np.uint32), dtype=wp.uint32,
                                     device=self.device)
        self.cell_reorder = bool(cell_reorder)
        self.graph_steps = (50 if self.device.is_cuda else 0) if graph_steps is None else int(graph_steps)
        self.walls, self.cells, self.meta = walls, cells, meta if meta is not None else {}
        self.samplers: dict = {}
        self.coefficients = params.coefficients(self.seed)
        n = model.particle_count
        # membrane vertices: the particle tail from membrane_first on (none: membrane_first = n)
        self.membrane_first = cells.vertex_offset if cells is not None else n
        self._coupling = cells.coupling if cells is not None else make_coefficients(0.0, params.cutoff, 1.0,
                                                                                    params.kT, params.dt)
        # the list and the reordering need every position in the box; unwrapped cells get a copy
        self._x_wrapped = wp.zeros(n, dtype=wp.vec3, device=self.device) if cells is not None else None
        self.neighbours = VerletList(n, model.box, params.cutoff, params.skin, self.device,
                                     replica_count=model.replica_count, membrane_first=self.membrane_first)
        self.pressure_terms = wp.zeros(n, dtype=wp.vec2, device=self.device)
        self._no_positions = wp.zeros(0, dtype=wp.vec3, device=self.device)
        # per replica: the contrast row (s, √s, C, √C) of the cytosol's pair friction and coupling
        ratios = np.broadcast_to(np.asarray(params.inner_viscosity_ratio if viscosity_ratio is None
                                            else viscosity_ratio, np.float64), (model.replica_count,))
        rows = [contrast_row(dataclasses.replace(params, inner_viscosity_ratio=float(c))) for c in ratios]
        self.replica_contrast = wp.array(np.array(rows, np.float32), dtype=wp.vec4, device=self.device)
        self.has_contrast = bool(np.any(ratios != 1.0))
        # the membrane branches compiled out without a cell, the cytosol's friction scale without a
        # viscosity contrast (wp.static flags)
        self._density_kernel, self._force_kernel = sdpd_kernels(has_membrane=cells is not None,
                                                                has_contrast=self.has_contrast)
        d0 = np.broadcast_to(np.asarray(params.density_ref if density_ref is None else density_ref, np.float64),
                             (model.replica_count,))
        # per replica: the EOS reference d0 and p(d0)/d0², the walls' pressure term without walls
        self.replica_density_ref = wp.array(d0.astype(np.float32), dtype=float, device=self.device)
        self._no_wall_pressure = wp.array(np.array([dataclasses.replace(params, density_ref=float(v))
                                                    .reference_pressure_term for v in d0], np.float32),
                                          dtype=float, device=self.device)
        self._scratch = {dt: wp.zeros(n, dtype=dt, device=self.device) for dt in (wp.vec3, wp.float32, wp.int32)}
        self._scratch["order"] = wp.zeros(n, dtype=wp.int32, device=self.device)
        self._graph = None
        self.list_growths: list[dict] = []  # each growth of the list's capacity (``_keep_list_headroom``)
        self.neighbours.flag_all()  # the first reordering and build cover every replica
        self._rebuild()
        # captured rebuilds cannot grow the capacity: the longest list of the start × 1.3 + 16 leaves
        # room for density fluctuations, and ``run`` grows it between graph launches as rows lengthen
        self.neighbours.fit_capacity(self._list_positions(), model.particle_type, model.particle_replica,
                                     margin=1.3, extra=16)
        if cells is not None:
            # and room for a second membrane layer: a particle where a deformed cell is thin or folded
            # can have both layers within reach for a few steps, too briefly for ``run``'s headroom
            # check (the likely cause of session 26's row of 215 entries for one build, against 133 at
            # rest, 61 of them vertices)
            layer = int(np.ceil(1.3 * int(self.neighbours.membrane_entries.numpy().max())))
            self.neighbours.fit_capacity(self._list_positions(), model.particle_type, model.particle_replica,
                                         margin=1.3, extra=16 + layer)
        self._membrane_pairs = self._allocate_membrane_pairs() if cells is not None else None
        self._initial_forces()

    # ---- the step -------------------------------------------------------------------------------
    def step(self):
        """One time step; the order is the module docstring's."""
        m, s, p = self.model, self.state, self.params
        n = m.particle_count
        # the cells' bounce starts from the positions before the drift, stored by the same pass
        x_start = self.cells.x_old if self.cells is not None else self._no_positions
        wp.launch(kint.integrate_first_half, n,
                  inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica,
                          m.replica_active, m.replica_body_force, m.replica_body_force_flip, m.box, s.particle_f,
                          s.particle_torque, p.dt],
                  outputs=[s.particle_x, s.particle_v, s.particle_omega, x_start], device=self.device)
        if self.cells is not None:
            self.cells.substep(self)
        if self.walls is not None:
            self.walls.reflect_at_walls(self)
        if self.cells is not None:
            self.cells.bounce_fluid(self)
        self.neighbours.flag_if_moved(s.particle_x, m.particle_replica)
        wp.capture_if(self.neighbours.rebuild_flag, on_true=self._rebuild)
        self._compute_forces()
        if self.walls is not None:
            self.walls.apply_wall_forces(self)
        if self.cells is not None:
            self.cells.add_membrane_forces(self)
        wp.launch(kint.integrate_second_half, n,
                  inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica,
                          m.replica_active, m.replica_body_force, m.replica_body_force_flip, m.box, s.particle_x,
                          s.particle_f, s.particle_torque, p.dt],
                  outputs=[s.particle_v, s.particle_omega], device=self.device)
        if self.walls is not None:
            self.walls.update_drive(self)
        for sampler in self.samplers.values():
            sampler.accumulate(self)
        if self.cells is not None:
            self.cells.recentre(self)
        wp.launch(reorder.advance_counter, 1, inputs=[s.step_counter], device=self.device)

    def run(self, n_steps: int):
        """n_steps steps; on CUDA as captured graphs of ``graph_steps`` steps launched back to back (the
        remainder uncaptured). A Verlet-list overflow (a list longer than the fixed capacity) is
        checked once at the end and raised: the forces since then missed pairs."""
        blocks = n_steps // self.graph_steps if self.graph_steps > 0 else 0
        if blocks:
            if self._graph is None:
                self._capture()
            for _ in range(blocks):
                wp.capture_launch(self._graph)
        for _ in range(n_steps - blocks * self.graph_steps):
            self.step()
        if self.neighbours.check_overflow():
            raise RuntimeError(
                f"Verlet list overflow before step {self.state.step}: a list needed "
                f"{int(self.neighbours.max_count.numpy()[0])} entries, capacity {self.neighbours.capacity}; "
                + self._full_rows())
        self._keep_list_headroom()

    def _full_rows(self) -> str:
        """Where the list filled up (host reads, for the overflow's message): how many rows are full,
        and the first one's particle, type, replica, position and parts (fluid and walls, vertices)."""
        nb = self.neighbours
        front, back = nb.count.numpy(), nb.membrane_entries.numpy()
        full = np.flatnonzero(front + back >= nb.capacity)
        if not len(full):
            return "no row is full now (the long row was rebuilt since)"
        i = int(full[0])
        kind = TYPE_NAMES.get(int(self.model.particle_type.numpy()[i]))
        x = self.state.particle_x.numpy()[i]
        return (f"{len(full)} full rows, the first of particle {i} ({kind}, replica "
                f"{int(self.model.particle_replica.numpy()[i])}) at ({x[0]:.2f}, {x[1]:.2f}, {x[2]:.2f}) µm: "
                f"{int(front[i])} fluid and wall entries, {int(back[i])} vertices")

    def _keep_list_headroom(self):
        """Grow the list's capacity ahead of its rows (``VerletList.keep_headroom``; the same rows, so
        bitwise neutral) and what has its shape, noted in ``list_growths`` (the run job logs each); the
        next ``run`` re-captures the graph."""
        m, old = self.model, self.neighbours.capacity
        if self.neighbours.keep_headroom(m.particle_type, m.particle_replica):
            self.list_growths.append({"step": self.state.step, "capacity_from": old,
                                      "capacity_to": self.neighbours.capacity})
            if self._membrane_pairs is not None:
                self._membrane_pairs = self._allocate_membrane_pairs()
            self._graph = None

    def _allocate_membrane_pairs(self) -> wp.array:
        """The membrane vertices' coupling pairs [capacity, vertices] (kernels/sdpd_forces.py), one
        column per vertex, one row per list slot."""
        return wp.zeros((self.neighbours.capacity, self.model.particle_count - self.membrane_first), dtype=wp.vec3,
                        device=self.device)

    @property
    def step_count(self) -> int:
        return self.state.step

    def add_sampler(self, name: str, sampler):
        """Sample ``sampler`` (a ``warpdld.walls.FlowSampler``) at the end of every step from now on;
        its state goes into ``state_dict`` under ``name``. The next ``run`` captures a new graph."""
        if name in self.samplers or name in _PARTS:
            raise ValueError(f"sampler name {name!r} is taken")
        self.samplers[name] = sampler
        self._graph = None

    def remove_samplers(self):
        self.samplers.clear()
        self._graph = None

    # ---- phases ---------------------------------------------------------------------------------
    def _initial_forces(self):
        """Every force term of the state as it is, for the first half kick (velocity Verlet)."""
        self._compute_forces()
        if self.walls is not None:
            self.walls.apply_wall_forces(self)
        if self.cells is not None:
            self.cells.initial_forces(self)

    def _compute_forces(self):
        n, first = self.model.particle_count, self.membrane_first
        s = self.state
        wp.launch(self._density_kernel, n, inputs=self._density_inputs(first),
                  outputs=[s.particle_density, self.pressure_terms], device=self.device)
        wp.launch(self._force_kernel, n, inputs=self._force_inputs(first), outputs=[s.particle_f, s.particle_torque],
                  device=self.device)
        if self._membrane_pairs is not None:
            wp.launch(fluid_membrane_forces, first, inputs=self._fluid_membrane_inputs(), outputs=[s.particle_f],
                      device=self.device)
            pairs = self._membrane_pairs
            wp.launch(membrane_pair_forces, pairs.shape, inputs=self._membrane_pair_inputs(),
                      outputs=[pairs], device=self.device)
            wp.launch(sum_membrane_pair_forces, pairs.shape[1],
                      inputs=[self.model.particle_replica, self.model.replica_active, first, self.neighbours.count,
                              pairs], outputs=[s.particle_f, s.particle_torque], device=self.device)

    def _density_inputs(self, membrane_first: int) -> list:
        """Launch inputs of the density pass (``kernels/sdpd_density.py``) with ``membrane_first``
        (the scene's, or the particle count to treat none as a vertex; ``tools/probe_pair_passes.py``)."""
        m, s, p, nb = self.model, self.state, self.params, self.neighbours
        wall_pressure = self.walls.wall_pressure_term if self.walls is not None else self._no_wall_pressure
        return [s.particle_x, m.particle_type, m.particle_replica, m.replica_active, wall_pressure, m.box,
                membrane_first, KERNEL_KINDS[p.kernel], p.cutoff, self.replica_density_ref, p.p0, p.alpha, p.b,
                nb.index, nb.count]

    def _force_inputs(self, membrane_first: int) -> list:
        """Launch inputs of the force pass (``kernels/sdpd_forces.py``), as ``_density_inputs``."""
        m, s, nb = self.model, self.state, self.neighbours
        return [s.particle_x, s.particle_v, s.particle_omega, m.particle_id, m.particle_type, m.particle_replica,
                self.replica_seed, m.replica_active, self.replica_contrast, self.pressure_terms, m.box,
                self.coefficients, membrane_first, s.step_counter, nb.index, nb.count]

    def _fluid_membrane_inputs(self) -> list:
        """Launch inputs of ``fluid_membrane_forces`` (the fluid side of the coupling, after the force
        pass): the vertex side's and the rows' membrane-entry counts."""
        nb = self.neighbours
        return self._membrane_pair_inputs() + [nb.membrane_entries, nb.coupled_rows, nb.coupled_start]

    def _membrane_pair_inputs(self) -> list:
        """Launch inputs of ``membrane_pair_forces``: the force pass's arrays less spin and SDPD coefficients."""
        m, s, nb = self.model, self.state, self.neighbours
        return [s.particle_x, s.particle_v, m.particle_id, m.particle_type, m.particle_replica, self.replica_seed,
                m.replica_active, self.replica_contrast, self.pressure_terms, m.box, self.membrane_first,
                self._coupling, s.step_counter, nb.index, nb.count]

    def _rebuild(self):
        """Reorder (optionally) and rebuild the list: kernels only, so it runs in conditional nodes."""
        if self.cell_reorder:
            self._reorder_by_cell()
        self.neighbours.build(self._list_positions(), self.model.particle_type, self.model.particle_replica,
                              all_replicas=False)

    def _list_positions(self) -> wp.array:
        """Positions wrapped into the box: particle_x itself, or a wrapped copy when cells (unwrapped
        membrane vertices) are present."""
        if self._x_wrapped is None:
            return self.state.particle_x
        wp.launch(wrapped_copy, self.model.particle_count,
                  inputs=[self.state.particle_x, self.model.particle_replica, self.model.box],
                  outputs=[self._x_wrapped], device=self.device)
        return self._x_wrapped

    def _reorder_by_cell(self):
        """Permute fluid and wall particles (indices below membrane_first) into cell order (cell-major,
        index order inside a cell); the membrane tail keeps its place (the mesh and bounce kernels
        index it)."""
        cells, k, m = self.neighbours.cells, self.membrane_first, self.model
        cells.sort(self._list_positions(), m.particle_replica, k)
        order = self._scratch["order"]
        wp.launch(reorder.flagged_order, k, inputs=[cells.members, m.particle_replica,
                                                    self.neighbours.replica_flag], outputs=[order],
                  device=self.device)
        gathers = {wp.vec3: reorder.gather_vec3, wp.float32: reorder.gather_float, wp.int32: reorder.gather_int}
        copies = {wp.vec3: reorder.copy_vec3, wp.float32: reorder.copy_float, wp.int32: reorder.copy_int}
        for owner, names in ((self.model, MODEL_PARTICLE_ARRAYS), (self.state, STATE_PARTICLE_ARRAYS)):
            for name in names:
                a = getattr(owner, name)
                tmp = self._scratch[a.dtype]
                wp.launch(gathers[a.dtype], k, inputs=[a, order], outputs=[tmp], device=self.device)
                wp.launch(copies[a.dtype], k, inputs=[tmp], outputs=[a], device=self.device)

    def _capture(self):
        with wp.ScopedCapture(device=self.device) as cap:
            for _ in range(self.graph_steps):
                self.step()
        self._graph = cap.graph

    # ---- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Host copies of everything a bit-exact resume needs, flat: ``state/<array>``, the (permuted)
        ``model/<array>``, the list's reference positions ``neighbour_x_ref`` (the list is rebuilt from
        them, identically), ``seeds``, and each part's own state dict under ``cells/``, ``walls/`` and
        each sampler's name."""
        d = {f"state/{k}": v for k, v in self.state.to_numpy().items()}
        d.update({f"model/{k}": getattr(self.model, k).numpy().copy() for k in MODEL_MUTABLE_ARRAYS})
        d["neighbour_x_ref"] = self.neighbours.x_ref.numpy().copy()
        d["seeds"] = np.array(self.seeds, np.int64)
        for name, part in self._parts().items():
            d.update({f"{name}/{k}": v for k, v in part.state_dict().items()})
        return d

    def load_state_dict(self, d: dict):
        """Put a ``state_dict`` back (into a simulation built from the same scene); raises ``KeyError``
        naming the missing arrays, ``ValueError`` on other seeds."""
        missing = sorted(set(self.state_dict_keys()) - set(d))
        if missing:
            raise KeyError(f"lacks {', '.join(missing[:3])}" + (" ..." if len(missing) > 3 else ""))
        saved = [int(v) for v in np.asarray(d["seeds"]).reshape(-1)]
        if saved != self.seeds:
            raise ValueError(f"checkpoint seeds {saved} differ from the simulation's {self.seeds}")
        group = lambda p: {k[len(p) + 1:]: v for k, v in d.items() if k.startswith(p + "/")}  # noqa: E731
        self.state.assign(group("state"))
        model = group("model")
        for k in MODEL_MUTABLE_ARRAYS:
            getattr(self.model, k).assign(model[k])
        for name, part in self._parts().items():
            part.load_state_dict(group(name))
        x_ref = self.neighbours.x_ref
        x_ref.assign(d["neighbour_x_ref"])
        self.neighbours.build(x_ref, self.model.particle_type, self.model.particle_replica)
        self._keep_list_headroom()  # a resumed run's rows may be longer than the builder's
        self._graph = None  # samplers' start steps are launch constants

    def state_dict_keys(self) -> list[str]:
        """The keys of ``state_dict`` (the particle arrays are not copied)."""
        keys = [f"state/{k}" for k in STATE_PARTICLE_ARRAYS + ("step_counter",)]
        keys += [f"model/{k}" for k in MODEL_MUTABLE_ARRAYS] + ["neighbour_x_ref", "seeds"]
        keys += [f"{name}/{k}" for name, part in self._parts().items() for k in part.state_dict()]
        return keys

    def _parts(self) -> dict:
        parts = {"cells": self.cells, "walls": self.walls, **self.samplers}
        return {k: v for k, v in parts.items() if v is not None}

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
