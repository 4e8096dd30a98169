"""The membrane's stiffness in the time step: its stable velocity-Verlet step (stiffest mode by power
iteration) and r-RESPA substeps (CellsInFluid.substep). A lone thermal cell of a stiff membrane
(µ 20× Table I) run in Simulation.step's order for the cell phases: beyond the stable step plain
velocity Verlet blows up, with substeps its energy is conserved and area and volume stay within 1 %;
substeps = 1 is bitwise the plain step."""
import dataclasses
import types

import numpy as np
import pytest
import warp as wp

from warpdld.cells import CellsInFluid
from warpdld.fluid import choose_parameters
from warpdld.kernels import integrate as kint
from warpdld.kernels.particle_types import MEMBRANE
from warpdld.membrane import MembraneModel, MembraneParameters, membrane_time_step, relax_fire
from warpdld.model import make_model, make_state
from warpdld.rbc_mesh import RBCMesh, load_rbc_mesh, mean_bond_length0

wp.config.log_level = wp.LOG_WARNING
AREA, VOLUME = 132.9, 90.21
STIFF = 20.0  # µ over Table I's


@pytest.fixture(scope="module")
def stiff_cell():
    """(mesh in the model's near-relaxed shape, sim membrane parameters at 20× µ, fluid params,
    MembraneTimeStep there)."""
    mesh = load_rbc_mesh()
    params, units, _ = choose_parameters()
    physical = MembraneParameters().with_shear_modulus(STIFF * MembraneParameters().shear_modulus)
    sim_membrane = physical.to_sim(units, mean_bond_length0(mesh), area_um2=AREA)
    model64 = MembraneModel(mesh, sim_membrane, dtype=wp.float64, area0=AREA, volume0=VOLUME)
    # start near equilibrium (forces below 1 % of the mesh shape's), so that A and V only fluctuate
    relaxed = relax_fire(model64, mesh.vertices.copy(), None, 2000, 20.0).x
    mesh = RBCMesh(vertices=relaxed, stress_free=mesh.stress_free, triangles=mesh.triangles)
    return mesh, sim_membrane, params, membrane_time_step(model64, relaxed, params.mass)


def cell_alone(mesh, sim_membrane, params, dt, substeps, seed=3):
    """A 'sim' holding only the cell's vertices (thermal velocities at k_BT), and its CellsInFluid."""
    n = mesh.vertex_count
    params = dataclasses.replace(params, dt=dt)
    lengths = (60.0, 60.0, 60.0)
    model = make_model(np.full(n, MEMBRANE, np.int32), np.full(n, params.mass, np.float32),
                       np.full(n, params.inertia, np.float32), lengths, (True, True, True))
    v = np.random.default_rng(seed).standard_normal((n, 3)) * np.sqrt(params.kT / params.mass)
    state = make_state(mesh.vertices + 30.0, v - v.mean(axis=0), np.zeros((n, 3)))
    cells = CellsInFluid(mesh, sim_membrane, params, model.box, 0, n, "cpu", area0_um2=AREA, volume0_um3=VOLUME,
                         substeps=substeps)
    no_list = types.SimpleNamespace(index=wp.zeros((1, n), dtype=wp.int32), count=wp.zeros(n, dtype=wp.int32),
                                    cutoff=params.cutoff)
    sim = types.SimpleNamespace(model=model, state=state, params=params, neighbours=no_list)
    cells.membrane.compute_area_volume(state.particle_x)
    cells.add_membrane_forces(sim)  # the forces of the start
    return sim, cells


def step(sim, cells, call_substep=True):
    """Simulation.step's order of the phases that touch the cell (no fluid, no walls)."""
    m, s, p = sim.model, sim.state, sim.params
    n = m.particle_count
    wp.launch(kint.integrate_first_half, n,
              inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica, m.replica_active, m.replica_body_force,
                      m.replica_body_force_flip, m.box, s.particle_f, s.particle_torque, p.dt],
              outputs=[s.particle_x, s.particle_v, s.particle_omega, cells.x_old])
    if call_substep:
        cells.substep(sim)
    cells.bounce_fluid(sim)
    s.particle_f.zero_()  # the fluid force pass would write the slow forces here
    cells.add_membrane_forces(sim)
    wp.launch(kint.integrate_second_half, n,
              inputs=[m.particle_type, m.particle_mass, m.particle_inertia, m.particle_replica, m.replica_active, m.replica_body_force,
                      m.replica_body_force_flip, m.box, s.particle_x, s.particle_f, s.particle_torque, p.dt],
              outputs=[s.particle_v, s.particle_omega])
    cells.recentre(sim)


def energy_and_shape(sim, cells):
    """(total energy [k_BT], worst relative area and volume deviation)."""
    x = sim.state.particle_x
    e = cells.membrane.energies(x)
    v = sim.state.particle_v.numpy().astype(np.float64)
    kinetic = 0.5 * sim.params.mass * float((v**2).sum())
    area, volume = cells.membrane.cell_area_volume(x)
    return kinetic + sum(e.values()), max(abs(area[0] / AREA - 1.0), abs(volume[0] / VOLUME - 1.0))


def test_stiffest_mode_scales_with_the_moduli_and_bending_binds(stiff_cell):
    mesh, sim_membrane, params, ts = stiff_cell
    table_i = MembraneParameters().to_sim(choose_parameters()[1], mean_bond_length0(mesh), area_um2=AREA)
    soft = membrane_time_step(MembraneModel(mesh, table_i, dtype=wp.float64, area0=AREA, volume0=VOLUME),
                              mesh.vertices, params.mass)
    # every modulus scales with µ (Γ fixed): the stiffest eigenvalue 20×, the stable step /√20
    assert ts.stiffness["total"] == pytest.approx(STIFF * soft.stiffness["total"], rel=0.03)
    assert ts.stable_dt == pytest.approx(soft.stable_dt / np.sqrt(STIFF), rel=0.03)
    # the bending modes bind; the other terms shift them little (their Hessians are indefinite off
    # equilibrium, so the sum's top eigenvalue need not exceed bending's)
    assert max(("wlc", "bending", "area_volume"), key=ts.stiffness.get) == "bending"
    assert 0.8 < ts.stiffness["total"] / ts.stiffness["bending"] < 1.2
    assert ts.substeps(0.9 * ts.stable_dt, safety=1.0) == 1 and ts.substeps(2.1 * ts.stable_dt, safety=1.0) == 3


def test_substeps_keep_a_stiff_membrane_that_plain_verlet_loses(stiff_cell):
    """dt = 1.5 × the stable step: plain velocity Verlet blows up; 3 substeps conserve the energy as
    well as plain Verlet at dt/3 over the same time, with area and volume within 1 %."""
    mesh, sim_membrane, params, ts = stiff_cell
    dt = 1.5 * ts.stable_dt  # beyond velocity Verlet's limit 2/ω for the fastest mode
    n_sub = ts.substeps(dt)
    assert n_sub == 3
    worst = {}
    for name, step_dt, substeps, steps in (("plain", dt, 1, 60), ("respa", dt, n_sub, 60),
                                           ("fine", dt / n_sub, 1, 60 * n_sub)):
        sim, cells = cell_alone(mesh, sim_membrane, params, step_dt, substeps)
        e0, _ = energy_and_shape(sim, cells)
        energy = shape = 0.0
        for k in range(steps):
            step(sim, cells)
            if (k + 1) % substeps == 0 or name != "fine":
                e, dev = energy_and_shape(sim, cells)
                energy = max(energy, abs(e - e0) if np.isfinite(e) else np.inf)
                shape = max(shape, dev if np.isfinite(dev) else np.inf)
        worst[name] = (energy, shape)
    thermal = 1.5 * mesh.vertex_count * params.kT  # the cell's kinetic energy at k_BT
    assert worst["plain"][0] > 100.0 * thermal or worst["plain"][1] > 0.05  # blown up
    assert worst["respa"][0] < 2.0 * worst["fine"][0] + 1.0
    assert worst["respa"][0] < 0.1 * thermal
    assert worst["respa"][1] < 0.01


def test_substeps_one_is_bitwise_the_plain_step_and_more_substeps_converge(stiff_cell):
    mesh, sim_membrane, params, ts = stiff_cell
    dt = 0.25 * ts.stable_dt
    runs = {}
    for name, substeps, call in (("plain", 1, False), ("respa1", 1, True), ("respa4", 4, True)):
        sim, cells = cell_alone(mesh, sim_membrane, params, dt, substeps)
        for _ in range(20):
            step(sim, cells, call_substep=call)
        runs[name] = (sim.state.particle_x.numpy().copy(), sim.state.particle_v.numpy().copy())
    np.testing.assert_array_equal(runs["plain"][0], runs["respa1"][0])
    np.testing.assert_array_equal(runs["plain"][1], runs["respa1"][1])
    # the same dynamics, integrated finer: positions agree to a small fraction of the 0.4 µm bonds
    assert np.abs(runs["respa4"][0] - runs["plain"][0]).max() < 2e-3
    assert np.abs(runs["respa4"][0] - runs["plain"][0]).max() > 0.0


def test_forgotten_substep_call_is_an_error(stiff_cell):
    mesh, sim_membrane, params, ts = stiff_cell
    sim, cells = cell_alone(mesh, sim_membrane, params, ts.stable_dt, 2)
    with pytest.raises(RuntimeError, match="substep was not called"):
        step(sim, cells, call_substep=False)
