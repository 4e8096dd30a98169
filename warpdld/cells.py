"""The cells in the fluid: membrane vertices as particles, bounce-back, inner fluid, viscous coupling.

A cell's vertices are MEMBRANE particles at the tail of the one particle set (``vertex_offset`` on,
cells contiguous), so the fluid's Verlet list holds fluid–membrane pairs too. What this module adds to
a step (``Simulation.step`` calls it; the order is listed there):

- ``x_old``: the positions before the drift, the bounce's start points (all particles), stored by
  ``Simulation.step``'s first half kick;
- ``substep`` (right after the first half kick and drift; nothing when ``substeps`` = 1): r-RESPA
  inner steps of the membrane vertices under the membrane forces alone, at h = dt/substeps;
- ``bounce_fluid``: the per-cell pass (``kernels/membrane_cells.py``: centre, reach, area, volume,
  image, one tiled launch), then fluid particles whose drift crossed a moving triangle are bounced
  back (``kernels/membrane_bounce.py``; candidates from the Verlet list), their momentum change goes
  to the triangle's vertices;
- ``add_membrane_forces``: WLC-POW, bending, area and volume, membrane viscosity in one launch
  (``kernels/membrane_forces.py``, A and V from the per-cell pass) onto the vertices; the
  fluid–membrane coupling is a pair term of the SDPD force pass (``kernels/membrane_coupling.py``);
- ``recentre``: a cell whose centre left the box is moved back by a lattice vector, as a whole (the
  per-cell pass's image decision: the vertices have not moved since).

Membrane stiffness and r-RESPA (Tuckerman, Berne & Martyna, J. Chem. Phys. 97, 1990 (1992); OpenMM's
MTSIntegrator, Mirheo's substep integrator). With n = ``substeps`` > 1 the membrane force F_m is the
fast force of the vertices and everything else (the fluid coupling, walls) the slow one F_s:

    v += ½dt F_s/m + ½h F_m/m;  n times [x += h v;  (F_m(x);  v += h F_m/m, but the last)];
    ... slow forces F_s(x) ...;  v += ½dt F_s/m + ½h F_m(x)/m

which is the step's two half kicks with the vertices' force F_s + F_m/n (``add_membrane_forces``
scales F_m by 1/n), and ``substep`` replacing their drift x += dt v by the inner loop. At n = 1 it is
the plain velocity-Verlet step, bit for bit. ``membrane_time_step`` gives the stable inner step.

Membrane vertices are never wrapped one by one (the mesh forces and the bounce need each cell
contiguous); the Verlet list and the cell reordering see a wrapped copy (``Simulation``), and the
reordering leaves the membrane tail in place. Fluid inside a cell is FLUID_INNER (labelled by winding
number when the scene is built), outside FLUID_OUTER; bounce-back keeps them apart. Vertex mass is
the fluid particle mass (Fedosov et al. 2010) at C ≤ 1; with a contrast C > 1 and the default
"matched" cytosol mass the cytosol weighs s m and the vertices (1 + C)/2 m (``weigh_cytosol``,
``SDPDParams.vertex_mass_scale``; docs/cells.md).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from .disk_cache import array_digest, cached_arrays, source_digest
from .errors import InputError
from .kernels.membrane_bounce import MembraneBounce
from .kernels.membrane_coupling import coupling_friction_rate, friction_for_no_slip, make_coefficients
from .kernels.particle_types import FLUID_INNER, FLUID_OUTER, MEMBRANE
from .membrane import MembraneModel, MembraneParameters, membrane_time_step, relax_fire
from .model import make_model, make_state
from .rbc_mesh import RBCMesh, load_cell_mesh, mean_bond_length0


@dataclasses.dataclass(frozen=True)
class CouplingSettings:
    """Fluid–membrane coupling (``kernels/membrane_coupling.py``).

    Attributes:
        exponent: k of the weight ω(r) = (1 − r/r_c)^k [-].
        cutoff_um: r_c [µm]; 0 = the SDPD cutoff (the list's radius bounds it).
        friction_scale: γ over the no-slip estimate of the module docstring there [-].
    """

    exponent: float = 1.0
    cutoff_um: float = 0.0
    friction_scale: float = 1.0


def orientation_rotation(theta_deg: float, phi_deg: float) -> np.ndarray:
    """Rotation [3, 3] taking the mesh's symmetry axis z to n = (cos Φ cos θ, cos Φ sin θ, sin Φ):
    θ the inclination in the x-y plane, Φ the tilt out of it (the paper's angles)."""
    a = math.radians(90.0 - phi_deg)
    t = math.radians(theta_deg)
    ry = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    rz = np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry


#: Largest vertex force [k_BT/µm] at which the start shape counts as relaxed (at Table I's µ; the
#: quick rbc-shape case: semi-axes within 0.1 % of the fully relaxed ones).
RELAX_FORCE_TOLERANCE = 1e-2
RELAX_MAX_STEPS = 20000
#: The code a relaxed shape depends on (its cache key).
RELAX_SOURCES = ("warpdld.cells", "warpdld.membrane", "warpdld.kernels.membrane_forces",
                 "warpdld.kernels.membrane_wlc", "warpdld.kernels.membrane_bending",
                 "warpdld.kernels.membrane_area_volume", "warpdld.kernels.membrane_moduli",
                 "warpdld.kernels.membrane_viscosity", "warpdld.kernels.membrane_cells")


def relaxed_shape(vertices: np.ndarray, mesh: RBCMesh, physical: MembraneParameters, units, area_um2: float,
                  volume_um3: float) -> np.ndarray:
    """The equilibrium of the membrane model from ``vertices`` [n, 3] µm (FIRE, float64, CPU): the cell
    starts at rest in its own model's shape, not in the mesh file's (for the shipped mesh W_eff would
    relax by about 7 % in the first milliseconds of a run otherwise). The shape depends on the moduli
    only through their ratios, which the Ca rule keeps, so it is relaxed at Table I's µ, where the
    force tolerance is calibrated. The result is cached (``warpdld.disk_cache``: about 14 s of FIRE per
    build otherwise, the same for every point of a sweep), keyed by the meshes, the parameters and the
    membrane code."""
    at_table_i = physical.with_shear_modulus(MembraneParameters().shear_modulus)
    sim = at_table_i.to_sim(units, mean_bond_length0(mesh), area_um2=area_um2)

    def relax():
        model = MembraneModel(mesh, sim, device="cpu", dtype=wp.float64, area0=area_um2, volume0=volume_um3)
        result = relax_fire(model, vertices, None, RELAX_MAX_STEPS, RELAX_FORCE_TOLERANCE)
        return {"x": result.x, "max_force": np.float64(result.max_force)}

    key = {"vertices": array_digest(vertices, mesh.stress_free, mesh.triangles), "membrane": repr(sim),
           "area_um2": area_um2, "volume_um3": volume_um3, "steps": RELAX_MAX_STEPS,
           "tolerance": RELAX_FORCE_TOLERANCE, "code": source_digest(*RELAX_SOURCES)}
    result = cached_arrays("relaxed_cell", key, relax)
    max_force = float(result["max_force"])
    if max_force >= RELAX_FORCE_TOLERANCE:
        raise InputError("cells.mesh", "(its shape)", f"a membrane that relaxes within {RELAX_MAX_STEPS} FIRE "
                         f"steps (largest force left {max_force:.3g} k_BT/µm)")
    return result["x"]


def place_cell(mesh: RBCMesh, area_um2: float, center_um, orientation_deg,
               relax=None) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, stress-free vertices) [n, 3] µm of one cell: scaled to the area A, relaxed by
    ``relax(vertices, scaled mesh)`` if given, rotated to the orientation and centred (volume
    centroid) at ``center_um``."""
    tri = mesh.triangles
    a, b, c = (mesh.vertices[tri[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    scale = math.sqrt(area_um2 / area)
    x = mesh.vertices * scale
    if relax is not None:
        x = relax(x, RBCMesh(vertices=x, stress_free=mesh.stress_free * scale, triangles=tri))
    a, b, c = (x[tri[:, k]] for k in range(3))
    vol6 = np.einsum("ij,ij->i", a, np.cross(b, c))
    centroid = ((a + b + c) * vol6[:, None]).sum(0) / (4.0 * vol6.sum())
    x = (x - centroid) @ orientation_rotation(*orientation_deg).T + np.asarray(center_um, float)
    return x, mesh.stress_free * scale


class CellsInFluid:
    """Membranes of ``cell_count`` cells coupled to the fluid of a Simulation (module docstring).

    Args:
        mesh: the cell's mesh (its stress-free shape and triangles set the rest lengths and areas).
        membrane: ``warpdld.membrane.SimMembraneParameters``.
        fluid_params: ``warpdld.fluid.SDPDParams`` (η, n, cutoff, dt, kT for the coupling).
        box: the simulation box; vertex_offset: particle index of vertex 0; device.
        area0_um2, volume0_um3: target area and volume per cell.
        coupling: ``CouplingSettings``.
        membrane_seed: seed of the membrane bond noise (membrane viscosity only).
        substeps: r-RESPA inner steps of the membrane per fluid step (module docstring; 1 = none).
        cell_replica: replica of each cell, non-decreasing (default all 0).

    Attributes:
        membrane: ``MembraneModel``; bounce: ``MembraneBounce``; coupling: ``CouplingCoefficients``;
        x_old: vec3 [particle_count] positions at the start of the step [µm]; substeps;
        coupling_friction_rate: μ_c [1/τ] the coupling adds to the fluid next to the membrane
            (``kernels/membrane_coupling.py``; for the time step).
    """

    def __init__(self, mesh: RBCMesh, membrane, fluid_params, box, vertex_offset: int,
                 particle_count: int, device, *, cell_count: int = 1, area0_um2: float, volume0_um3: float,
                 coupling: CouplingSettings = CouplingSettings(), membrane_seed: int = 0, substeps: int = 1,
                 cell_replica=None):
        self.device = wp.get_device(device)
        self.mesh, self.area0_um2, self.volume0_um3, self.coupling_settings = mesh, area0_um2, volume0_um3, coupling
        self.vertex_offset, self.cell_count = int(vertex_offset), int(cell_count)
        self.membrane = MembraneModel(mesh, membrane, cell_count, vertex_offset, device=self.device,
                                      area0=area0_um2, volume0=volume0_um3)
        self.triangles = np.asarray(mesh.triangles, np.int32)
        self.cell_replica = np.zeros(cell_count, np.int32) if cell_replica is None else np.asarray(cell_replica,
                                                                                                   np.int32)
        self.bounce = MembraneBounce(self.membrane.tri_vertices, self.membrane.vertex_cell, vertex_offset, box,
                                     device=self.device, cell_replica=self.cell_replica,
                                     particle_count=particle_count)
        cutoff = coupling.cutoff_um or fluid_params.cutoff
        if not 0.0 < cutoff <= fluid_params.cutoff:
            raise InputError("coupling.cutoff_um", coupling.cutoff_um, f"0 or in (0, {fluid_params.cutoff:g}] "
                             "(the SDPD cutoff bounds the list)")
        vertex_area = area0_um2 / mesh.vertex_count
        self.gamma = coupling.friction_scale * friction_for_no_slip(
            fluid_params.eta, vertex_area, fluid_params.number_density, cutoff, coupling.exponent)
        self.coupling = make_coefficients(self.gamma, cutoff, coupling.exponent, fluid_params.kT, fluid_params.dt)
        # the friction rate the membrane adds to the fluid next to it (× C / mass scale on the cytosol
        # side): the explicit step needs dt (μ_fluid + this) below its friction Courant limit
        self.coupling_friction_rate = cytosol_side_factor(fluid_params) * coupling_friction_rate(
            self.gamma, vertex_area, fluid_params.mass, cutoff, coupling.exponent)
        self.dt, self.membrane_seed = float(fluid_params.dt), int(membrane_seed)
        self.membrane.set_noise_seed(self.membrane_seed)  # before any capture (a host write)
        self.x_old = wp.zeros(particle_count, dtype=wp.vec3, device=self.device)
        self.viscous = any(p.gamma_t > 0.0 or p.gamma_c > 0.0 for p in self.membrane.cell_params)
        if int(substeps) < 1:
            raise InputError("cells.substeps", substeps, "an integer >= 1")
        self.substeps = int(substeps)
        self._x_inner = wp.zeros(self.membrane.vertex_count, dtype=wp.vec3, device=self.device)
        self._substepped = False

    # ---- phases of a step (Simulation.step) -----------------------------------------------------
    def substep(self, sim):
        """r-RESPA inner loop of the vertices (module docstring): called right after the first half
        kick and drift; their drift x += dt v is replaced by ``substeps`` inner steps of h = dt/n
        from x_old. Launches: 1 + 3 (n − 1); nothing at n = 1."""
        if self.substeps == 1:
            return
        from .kernels.membrane_forces import membrane_first_drift, membrane_kick_drift
        m, s, mem = sim.model, sim.state, self.membrane
        n, h, off = self.substeps, self.dt / self.substeps, self.vertex_offset
        buffers = [(s.particle_x, off), (self._x_inner, 0)]
        cur = (n - 1) % 2  # the last inner drift must land in particle_x
        wp.launch(membrane_first_drift, mem.vertex_count,
                  inputs=[self.x_old, s.particle_v, m.particle_replica, m.replica_active, off, h],
                  outputs=[buffers[cur][0], buffers[cur][1]], device=self.device)
        for _ in range(n - 1):
            x_in, in_off = buffers[cur]
            mem.compute_area_volume(x_in, in_off)
            mem.compute_curvature(x_in, in_off)
            wp.launch(membrane_kick_drift, mem.vertex_count,
                      inputs=[x_in, in_off, off, m.particle_mass, m.particle_replica, m.replica_active,
                              *mem._topology(), h],
                      outputs=[s.particle_v, buffers[1 - cur][0], buffers[1 - cur][1]], device=self.device)
            cur = 1 - cur
        self._substepped = True

    def bounce_fluid(self, sim):
        if self.substeps > 1 and not self._substepped:
            raise RuntimeError(f"cells.substeps = {self.substeps} but CellsInFluid.substep was not called "
                               "after the first half kick of this step")
        self._substepped = False
        m, s = sim.model, sim.state
        self.bounce.measure(self.x_old, s.particle_x, self.membrane.cell_area, self.membrane.cell_volume)
        self.bounce.bounce(m.particle_type, m.particle_replica, m.particle_mass, self.x_old, s.particle_x,
                           s.particle_v, self.dt, sim.neighbours, measured=True, replica_active=m.replica_active)

    def add_membrane_forces(self, sim):
        """All membrane terms in one launch; A and V from this step's per-cell pass (``bounce_fluid``;
        the vertices have not moved since). With substeps the conservative part counts 1/n."""
        self._membrane_forces(sim, measured=True)

    def initial_forces(self, sim):
        """The membrane terms of the state as it is (``Simulation``'s start, before the first half
        kick), A and V measured here."""
        self._membrane_forces(sim, measured=False)

    def _membrane_forces(self, sim, measured: bool):
        s = sim.state
        viscous = (s.particle_v, self.dt, self.membrane_seed, s.step_counter, True) if self.viscous else None
        self.membrane.eval_forces(s.particle_x, s.particle_f, measured=measured, scale=1.0 / self.substeps,
                                  viscous=viscous)

    def recentre(self, sim):
        self.bounce.recentre(sim.state.particle_x, measured=True)

    # ---- checkpoints --------------------------------------------------------------------------------
    def _carried(self) -> dict:
        return {"bounce_counters": self.bounce.counters, "cell_lattice_offset": self.bounce.cell_lattice_offset}

    def state_dict(self) -> dict:
        """Host copies of what carries over between steps besides the particle state: the bounce
        counters and the cells' lattice offsets (their unwrapped positions)."""
        return {k: a.numpy().copy() for k, a in self._carried().items()}

    def load_state_dict(self, d: dict):
        for k, a in self._carried().items():
            a.assign(d[k])

    # ---- observables ------------------------------------------------------------------------------
    def unwrapped_vertices(self, sim) -> np.ndarray:
        """Vertex positions [cell_count, n, 3] µm in unwrapped coordinates (continuous in time)."""
        n = self.membrane.vertices_per_cell
        x = sim.state.particle_x.numpy()[self.vertex_offset:].astype(np.float64).reshape(self.cell_count, n, 3)
        k = self.bounce.cell_lattice_offset.numpy().astype(np.float64)
        box = sim.model
        shift = np.array([box.shift_of(r) for r in self.cell_replica])
        t = np.stack([k[:, 0] * box.box_lengths[0], k[:, 0] * shift + k[:, 1] * box.box_lengths[1],
                      k[:, 2] * box.box_lengths[2]], axis=1)
        return x + t[:, None, :]

    def report(self, sim) -> dict:
        """Bounces and fallbacks so far, steps in which a bounce candidate radius exceeded the list
        cutoff (crossings could have been missed; 0 expected), relative area and volume deviation
        (worst cell)."""
        counters = self.bounce.counters.numpy()
        area, volume = self.membrane.cell_area_volume(sim.state.particle_x)
        a0 = self.membrane.cell_area0.numpy().astype(np.float64)
        v0 = self.membrane.cell_volume0.numpy().astype(np.float64)
        return {"bounces": int(counters[0]), "bounce_fallbacks": int(counters[1]),
                "bounce_reach_exceeded": int(counters[2]),
                "area_deviation": float(np.max(np.abs(area / a0 - 1.0))),
                "volume_deviation": float(np.max(np.abs(volume / v0 - 1.0)))}


def add_cells(scene, model, state, meta, device, *, coupling: CouplingSettings = CouplingSettings()):
    """Append the scene's cell(s) to a built fluid (``warpdld.builder.build``): membrane vertices as
    MEMBRANE particles at the tail (at rest, of ``SDPDParams.vertex_mass_scale`` × the fluid's mass, in
    the model's relaxed shape), the fluid inside labelled FLUID_INNER (``weigh_cytosol``).

    Returns (model, state, cells): new Model and State holding the extra particles, and the
    ``CellsInFluid`` to assign to ``Simulation.cells``, with ``substeps`` from the membrane's stable
    step (``membrane_time_step`` at the placed shape and the scene's moduli). meta gains
    ``cell_parameters`` (physical MembraneParameters after the Ca rule), ``vertex_offset``,
    ``inner_fluid_count`` and ``membrane_time_step`` (``MembraneTimeStep``).
    """
    c, params, units = scene.cells, meta["params"], meta["units"]
    mesh = load_cell_mesh(c.mesh)
    physical = cell_parameters(scene, meta)
    relax = lambda x, scaled: relaxed_shape(x, scaled, physical, units, c.area_um2, c.volume_um3)  # noqa: E731
    vertices, stress_free = place_cell(mesh, c.area_um2, c.center_um, c.orientation_deg, relax=relax)
    mesh = RBCMesh(vertices=vertices, stress_free=stress_free, triangles=mesh.triangles)
    sim_membrane = physical.to_sim(units, mean_bond_length0(mesh), area_um2=c.area_um2)

    types = model.particle_type.numpy()
    offset, nv = len(types), len(vertices)
    n = offset + nv
    x = np.concatenate([state.particle_x.numpy(), vertices.astype(np.float32)])
    v = np.concatenate([state.particle_v.numpy(), np.zeros((nv, 3), np.float32)])
    omega = np.concatenate([state.particle_omega.numpy(), np.zeros((nv, 3), np.float32)])
    types = np.concatenate([types, np.full(nv, MEMBRANE, np.int32)])
    box = model.box
    vertex_mass = params.mass * params.vertex_mass_scale
    new_model = make_model(types, np.concatenate([model.particle_mass.numpy(), np.full(nv, vertex_mass, np.float32)]),
                           np.concatenate([model.particle_inertia.numpy(), np.full(nv, params.inertia, np.float32)]),
                           model.box_lengths, model.box_periodic, model.box_shift, device=device)
    new_model.replica_body_force.assign(model.replica_body_force.numpy())
    new_model.replica_body_force_flip.assign(model.replica_body_force_flip.numpy())
    new_state = make_state(x, v, omega, device=device)
    stiffness = membrane_time_step(MembraneModel(mesh, sim_membrane, device="cpu", dtype=wp.float64,
                                                 area0=c.area_um2, volume0=c.volume_um3), vertices, vertex_mass)
    cells = CellsInFluid(mesh, sim_membrane, params, box, offset, n, device,
                         area0_um2=c.area_um2, volume0_um3=c.volume_um3, coupling=coupling,
                         membrane_seed=scene.run.seed, substeps=stiffness.substeps(params.dt))
    cells.bounce.label_fluid(new_model.particle_type, new_model.particle_replica, new_state.particle_x)
    labelled = new_model.particle_type.numpy()
    weigh_cytosol(new_model, new_state, labelled == FLUID_INNER, params.inner_mass_scale)
    meta.update(cell_parameters=physical, vertex_offset=offset, membrane_time_step=stiffness,
                inner_fluid_count=int((labelled == FLUID_INNER).sum()),
                fluid_count=int(((labelled == FLUID_INNER) | (labelled == FLUID_OUTER)).sum()))
    return new_model, new_state, cells


def weigh_cytosol(model, state, inner: np.ndarray, scale: float) -> None:
    """Cytosol particles (mask ``inner``) get ``scale`` × their mass and moment of inertia
    (``SDPDParams.inner_mass_scale``), and their velocities about the cytosol's mean and their spins
    1/√scale ×, so that they start at k_BT."""
    if scale == 1.0 or not inner.any():
        return
    root = math.sqrt(scale)
    for name in ("particle_mass", "particle_inertia"):
        a = getattr(model, name).numpy()
        a[inner] *= np.float32(scale)
        getattr(model, name).assign(a)
    v = state.particle_v.numpy()
    mean = v[inner].mean(axis=0)
    v[inner] = mean + (v[inner] - mean) / root
    state.particle_v.assign(v)
    omega = state.particle_omega.numpy()
    omega[inner] /= root
    state.particle_omega.assign(omega)


def cytosol_side_factor(fluid_params) -> float:
    """The larger side's coupling friction rate over the solvent side's: C γ on cytosol particles of
    ``inner_mass_scale`` × m gives C / mass scale there (1 on the solvent side)."""
    return max(1.0, fluid_params.inner_viscosity_ratio / fluid_params.inner_mass_scale)


def scene_coupling_friction_rate(scene, fluid_params, coupling: CouplingSettings = CouplingSettings()) -> float:
    """μ_c [1/τ] that the scene's cell adds to the friction rate of the fluid next to its membrane
    (× ``cytosol_side_factor`` on the cytosol side; ``fluid_params`` with the cell's contrast, as
    ``builder.step_parameters`` passes them): the number ``CellsInFluid.coupling_friction_rate`` holds,
    known before the cell is built, so that the builder can choose dt for the sum of the two rates."""
    c = scene.cells
    cutoff = coupling.cutoff_um or fluid_params.cutoff
    vertex_area = c.area_um2 / load_cell_mesh(c.mesh).vertex_count
    gamma = coupling.friction_scale * friction_for_no_slip(
        fluid_params.eta, vertex_area, fluid_params.number_density, cutoff, coupling.exponent)
    return cytosol_side_factor(fluid_params) * coupling_friction_rate(gamma, vertex_area, fluid_params.mass, cutoff,
                                                                      coupling.exponent)


def cell_parameters(scene, meta) -> MembraneParameters:
    """Physical membrane parameters of the scene's cell: Table I moduli from ``[cells]``, then with
    flow.capillary_number > 0 µ set from Ca = γ̇ η D_r/µ (γ̇ = ``Scene.flow_shear_rate_per_s``: u_max/G,
    or the shear drive's rate) and κ, ka, kd, kv scaled with it (Γ fixed), as the paper does."""
    c, f = scene.cells, scene.fluid
    kT = 1.380649e-23 * f.temperature_K
    tension = kT / 1e-12  # k_BT/µm² in N/m
    base = MembraneParameters(
        shear_modulus=c.shear_modulus_uN_m, bending_rigidity=c.bending_kT, spontaneous_curvature=c.spontaneous_curvature,
        x0=c.x0, area_modulus_global=c.ka * tension * 1e6, area_modulus_local=c.kd * tension * 1e6,
        volume_modulus=c.kv * kT / 1e-18, membrane_viscosity=c.membrane_viscosity_Pas_m)
    if scene.flow.capillary_number <= 0.0:
        return base
    shear_rate = scene.flow_shear_rate_per_s
    return base.for_capillary_number(scene.flow.capillary_number, shear_rate, f.viscosity_Pas, c.area_um2)
