"""The cell in the fluid: coupling force, friction rule, membrane tail kept out of the reordering,
recentring by lattice vectors, and a cell in a periodic box of fluid (momentum, no leaks)."""
import math

import numpy as np
import pytest
import warp as wp

from warpdld.builder import build
from warpdld.kernels.membrane_bounce import MembraneBounce
from warpdld.kernels.membrane_coupling import (CouplingCoefficients, coupling_force, friction_for_no_slip,
                                               make_coefficients)
from warpdld.kernels.neighbours import Box, box_displacement, make_box
from warpdld.kernels.pair_random import pair_normals, step_key
from warpdld.kernels.particle_types import FLUID_INNER, MEMBRANE, is_fluid
from warpdld.kernels.sdpd_forces import fluid_membrane_force
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

BOX_UM = 12.0  # smallest periodic box that holds the cell with room for the list and the bounce


@wp.kernel
def _pair_forces(rij: wp.array(dtype=wp.vec3), vij: wp.array(dtype=wp.vec3), coeff: CouplingCoefficients,
                 seed: wp.uint32, f_ij: wp.array(dtype=wp.vec3), f_ji: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    key = step_key(seed, 7)
    xi = pair_normals(key, 2 * k, 2 * k + 1)  # ids 2k < 2k+1: sign +1 from i's side, -1 from j's
    f_ij[k] = coupling_force(rij[k], vij[k], xi, coeff, 1.0, 1.0)
    f_ji[k] = coupling_force(-rij[k], -vij[k], -xi, coeff, 1.0, 1.0)


def test_coupling_force_is_pair_antisymmetric_central_and_obeys_fluctuation_dissipation():
    rng = np.random.default_rng(4)
    n, dt, gamma, cutoff = 20000, 1e-3, 3.0, 1.0
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    r = 0.5
    rij = direction * r
    coeff = make_coefficients(gamma, cutoff, 1.0, 1.0, dt)
    arr = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device="cpu")  # noqa: E731
    out = [wp.zeros(n, dtype=wp.vec3, device="cpu") for _ in range(2)]
    wp.launch(_pair_forces, n, inputs=[arr(rij), arr(np.zeros((n, 3))), coeff, wp.uint32(11)], outputs=out,
              device="cpu")
    f_ij, f_ji = (o.numpy().astype(np.float64) for o in out)
    np.testing.assert_allclose(f_ij, -f_ji, atol=1e-5)
    assert np.abs(np.cross(f_ij, direction)).max() < 1e-4  # central: no torque
    w = 1.0 - r / cutoff
    along = np.einsum("ij,ij->i", f_ij, direction)
    assert np.var(along) * dt == pytest.approx(2.0 * gamma * w, rel=0.04)  # <F^R F^R> dt = 2 kT γ ω
    # dissipation: a relative velocity along e is damped by γ ω, one across e not at all
    v = np.zeros((n, 3))
    v[:, 0] = 1.0
    coeff0 = make_coefficients(gamma, cutoff, 1.0, 1.0, dt)
    coeff0.noise = 0.0
    wp.launch(_pair_forces, n, inputs=[arr(rij), arr(v), coeff0, wp.uint32(11)], outputs=out, device="cpu")
    expected = -gamma * w * direction[:, :1] * direction
    np.testing.assert_allclose(out[0].numpy(), expected, atol=1e-5)


def test_no_slip_friction_matches_the_half_space_integral():
    """γ n ∫_{z>0} ω(r) z x²/r² dV = η A_v, evaluated by quadrature (independent of the closed form)."""
    eta, area, density, cutoff, k = 2.5, 0.133, 9.0, 1.0, 1.0
    gamma = friction_for_no_slip(eta, area, density, cutoff, k)
    r = np.linspace(0.0, cutoff, 801)
    theta = np.linspace(0.0, 0.5 * np.pi, 401)
    phi = np.linspace(0.0, 2.0 * np.pi, 401)
    R, T, P = np.meshgrid(r, theta, phi, indexing="ij")
    integrand = (1.0 - R / cutoff) ** k * (R * np.cos(T)) * (R * np.sin(T) * np.cos(P)) ** 2 / np.maximum(R, 1e-30) ** 2
    integrand *= R**2 * np.sin(T)
    integral = np.trapezoid(np.trapezoid(np.trapezoid(integrand, phi, axis=2), theta, axis=1), r)
    assert gamma * density * integral == pytest.approx(eta * area, rel=1e-3)


def test_recentre_moves_a_cell_back_by_one_lattice_vector_with_the_row_shift():
    box = make_box((20.0, 20.0, 10.0), (True, True, False), shift=2.4)
    rng = np.random.default_rng(1)
    cell = rng.uniform(-1.0, 1.0, (12, 3)) + np.array([21.0, 5.0, 5.0])  # centre past x = Lx
    other = rng.uniform(-1.0, 1.0, (12, 3)) + np.array([5.0, 5.0, 5.0])  # inside: stays
    tri = np.array([[0, 1, 2]], np.int32)
    tris = np.concatenate([tri, tri + 12])
    bounce = MembraneBounce(tris, np.repeat([0, 1], 12), 3, box, device="cpu")
    x0 = np.concatenate([np.zeros((3, 3)), cell, other]).astype(np.float32)
    x = wp.array(x0, dtype=wp.vec3, device="cpu")
    bounce.recentre(x)
    moved = x.numpy()
    np.testing.assert_allclose(moved[3:15], cell - np.array([20.0, 2.4, 0.0]), atol=1e-5)
    np.testing.assert_array_equal(moved[15:], x0[15:])
    np.testing.assert_array_equal(bounce.cell_lattice_offset.numpy(), [[1, 0, 0], [0, 0, 0]])


@pytest.fixture(scope="module")
def cell_in_box():
    """A cell at rest in a 12 µm periodic box of fluid at 9 µm⁻³ (CPU)."""
    scene = load_scene("scenes/periodic_box.toml", [f"geometry.box_um=[{BOX_UM},{BOX_UM},{BOX_UM}]",
                                                    "cells.count=1"])
    model, state, _, meta = build(scene, "cpu")
    return scene, model, state, meta


def _momentum(sim):
    v = sim.state.particle_v.numpy().astype(np.float64)
    return (sim.model.particle_mass.numpy()[:, None] * v).sum(axis=0)


def test_cell_is_built_at_the_particle_tail_relaxed_with_its_cytosol_labelled(cell_in_box):
    scene, model, state, meta = cell_in_box
    cells = meta["cells"]
    types = model.particle_type.numpy()
    assert (types[cells.vertex_offset:] == MEMBRANE).all() and len(types) - cells.vertex_offset == 1000
    # cytosol: number density times the cell volume, within the lattice's granularity
    assert meta["inner_fluid_count"] == pytest.approx(9.0 * scene.cells.volume_um3, rel=0.03)
    area, volume = cells.membrane.cell_area_volume(state.particle_x)
    # relaxed in the model (the constraints' compliance leaves A and V within 0.2 % of their targets),
    # with the paper's rest semi-axes (rbc-shape: a0 = 4.277, b0 = 4.272, c0 = 1.442 µm)
    assert area[0] == pytest.approx(scene.cells.area_um2, rel=2e-3)
    assert volume[0] == pytest.approx(scene.cells.volume_um3, rel=2e-3)
    from warpdld.analysis.cell_shape import measure_cell_shape

    shape = measure_cell_shape(state.particle_x.numpy()[cells.vertex_offset:].astype(np.float64), cells.triangles)
    np.testing.assert_allclose(shape.semi_axes, (4.277, 4.272, 1.442), rtol=0.02)


def test_membrane_substeps_inside_simulation_step_keep_momentum_and_shape(cell_in_box):
    """Simulation.step with r-RESPA membrane substeps (n = 3): the inner loop runs where the step
    expects it (a missing call would raise), total momentum is conserved (the membrane force sums to
    zero at every inner step) and area and volume hold."""
    scene, model, state0, meta = cell_in_box
    from warpdld.model import State
    state = State.from_numpy(state0.to_numpy(), "cpu")
    cells = meta["cells"]
    cells.substeps = 3
    try:
        sim = Simulation(model, state, meta["params"], device="cpu", seed=4, cells=cells, cell_reorder=False)
        p0 = _momentum(sim)
        thermal = math.sqrt(model.particle_count * meta["params"].kT * meta["params"].mass)
        for _ in range(15):
            sim.step()
        assert np.abs(_momentum(sim) - p0).max() < 1e-5 * thermal
        report = cells.report(sim)
        assert report["area_deviation"] < 0.01 and report["volume_deviation"] < 0.01
        assert report["bounce_reach_exceeded"] == 0
    finally:
        cells.substeps = 1


@wp.kernel
def _brute_force_coupling(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), particle_id: wp.array(dtype=wp.int32),
                          particle_type: wp.array(dtype=wp.int32), pressure_terms: wp.array(dtype=wp.vec2), box: Box,
                          first: int, n: int, contrast: wp.vec4, coupling: CouplingCoefficients,
                          step_counter: wp.array(dtype=wp.int32), seed: wp.uint32, out: wp.array(dtype=wp.vec3)):
    """The coupling force on fluid particle i from every membrane vertex [first, n) (minimum image)."""
    i = wp.tid()
    f = wp.vec3()
    if is_fluid(particle_type[i]):
        key = step_key(seed, step_counter[0])
        for j in range(first, n):
            f += fluid_membrane_force(key, particle_id[i], particle_id[j], box_displacement(x[i] - x[j], box),
                                      v[i] - v[j], pressure_terms[i][1] < 0.0, contrast, coupling)
    out[i] = f


def test_fluid_side_of_the_coupling_is_every_vertex_pair_and_balances_the_vertex_side(cell_in_box):
    """The fluid side of the coupling, added after the force pass from the back parts of the rows
    (``membrane_entries`` vertices each, ``build_verlet_list``), equals a brute-force sum over every
    vertex of the cell for every fluid particle, and the vertex side is its exact opposite in total."""
    scene, model, state0, meta = cell_in_box
    from warpdld.model import State
    state = State.from_numpy(state0.to_numpy(), "cpu")
    cells = meta["cells"]
    sim = Simulation(model, state, meta["params"], device="cpu", seed=5, cells=cells, cell_reorder=False)
    sim.run(3)
    nb, first, n = sim.neighbours, sim.membrane_first, model.particle_count
    index, count, back = nb.index.numpy(), nb.count.numpy(), nb.membrane_entries.numpy()
    assert all((index[:count[i], i] < first).all() for i in range(n))  # the front: fluid and walls
    assert all((index[nb.capacity - back[i]:, i] >= first).all() for i in range(first))  # the back: vertices
    assert not back[first:].any()  # a vertex lists no vertices
    assert 0 < np.count_nonzero(back[:first]) < first // 4  # only the particles near the membrane

    sim._compute_forces()
    total = sim.state.particle_f.numpy().astype(np.float64)
    wp.launch(sim._force_kernel, n, inputs=sim._force_inputs(first),
              outputs=[sim.state.particle_f, sim.state.particle_torque], device="cpu")
    sdpd_only = sim.state.particle_f.numpy().astype(np.float64)
    reference = wp.zeros(first, dtype=wp.vec3, device="cpu")
    wp.launch(_brute_force_coupling, first,
              inputs=[state.particle_x, state.particle_v, model.particle_id, model.particle_type, sim.pressure_terms,
                      model.box, first, n, wp.vec4(*sim.replica_contrast.numpy()[0]), sim._coupling,
                      state.step_counter, wp.uint32(int(sim.replica_seed.numpy()[0]))],
              outputs=[reference], device="cpu")
    ref = reference.numpy().astype(np.float64)
    scale = np.abs(ref).max()
    assert scale > 0
    np.testing.assert_allclose((total - sdpd_only)[:first], ref, rtol=0, atol=1e-4 * scale)
    # after the pair passes a vertex holds its coupling force only (the membrane terms come later)
    np.testing.assert_allclose(total[first:].sum(axis=0), -ref.sum(axis=0), rtol=0, atol=1e-3 * scale)


def _with_capacity(sim, capacity: int):
    """``sim`` with its list reallocated to ``capacity`` entries per row and rebuilt at once."""
    nb = sim.neighbours
    nb._alloc(capacity)
    nb.max_count.zero_()
    nb.build(nb.x_ref, sim.model.particle_type, sim.model.particle_replica)
    sim._membrane_pairs = sim._allocate_membrane_pairs()
    sim._graph = None


def test_list_grows_ahead_of_its_rows_with_the_same_steps_and_an_overflow_names_the_row(cell_in_box):
    """A list filled past 90 % grows at the end of ``run`` and the steps after it are bitwise those of
    a list that was large from the start; a list too short for a row stops the run with the row's
    particle, type and parts in the message."""
    scene, model, state0, meta = cell_in_box
    from warpdld.model import State

    def fresh():  # no reordering: the fixture's model stays as built
        return Simulation(model, State.from_numpy(state0.to_numpy(), "cpu"), meta["params"], device="cpu", seed=5,
                          cells=meta["cells"], cell_reorder=False)

    roomy = fresh()
    tight = fresh()
    need = int(tight.neighbours.max_count.numpy()[0])
    _with_capacity(tight, need + 1)
    tight.run(2)
    assert tight.neighbours.capacity == int(np.ceil(need * 1.3)) + 16
    assert tight.list_growths == [{"step": 2, "capacity_from": need + 1, "capacity_to": tight.neighbours.capacity}]
    tight.run(2)
    roomy.run(4)
    np.testing.assert_array_equal(tight.state.particle_x.numpy(), roomy.state.particle_x.numpy())
    np.testing.assert_array_equal(tight.state.particle_v.numpy(), roomy.state.particle_v.numpy())

    short = fresh()
    _with_capacity(short, need // 2)
    with pytest.raises(RuntimeError, match=r"Verlet list overflow before step 1: .* full rows, the first of "
                                           r"particle \d+ \((fluid_outer|fluid_inner|membrane)"):
        short.run(1)


def test_cell_in_fluid_keeps_momentum_fluids_apart_and_membrane_tail_in_place(cell_in_box):
    """60 steps with reordering rebuilds: total momentum is conserved (pair forces antisymmetric,
    membrane forces translation invariant, bounce impulses exact in fixed point), no fluid particle
    changes side (the winding-number labelling at the end agrees with the types carried along),
    the membrane tail keeps its order, area and volume hold."""
    scene, model0, state0, meta = cell_in_box
    from warpdld.model import State
    state = State.from_numpy(state0.to_numpy(), "cpu")
    model = model0  # reordering permutes it in place: this test is the fixture's last user
    cells = meta["cells"]
    sim = Simulation(model, state, meta["params"], device="cpu", seed=3, cells=cells)
    p0 = _momentum(sim)
    thermal = math.sqrt(model.particle_count * meta["params"].kT * meta["params"].mass)
    builds0 = sim.neighbours.builds
    for k in range(60):
        if k % 20 == 10:  # thermal motion alone would not cross skin/2 this soon: force two rebuilds
            sim.neighbours.rebuild_flag.fill_(1)
        sim.step()
    assert sim.neighbours.builds >= builds0 + 3  # the reordering ran (forced twice, and by motion)
    assert np.abs(_momentum(sim) - p0).max() < 1e-5 * thermal
    off = cells.vertex_offset
    np.testing.assert_array_equal(model.particle_id.numpy()[off:], np.arange(off, model.particle_count))
    assert (model.particle_type.numpy()[off:] == MEMBRANE).all()
    counters = cells.bounce.counters.numpy()
    assert counters[0] > 0
    relabelled = wp.clone(model.particle_type)
    cells.bounce.label_fluid(relabelled, model.particle_replica, state.particle_x)
    np.testing.assert_array_equal(relabelled.numpy(), model.particle_type.numpy())
    assert int((model.particle_type.numpy() == FLUID_INNER).sum()) == meta["inner_fluid_count"]
    report = cells.report(sim)
    assert report["area_deviation"] < 0.01 and report["volume_deviation"] < 0.01
    v = state.particle_v.numpy()[off:]
    assert 0.8 < float((v**2).sum(axis=1).mean()) / 3.0 < 1.25  # vertices at the fluid's temperature


def _pair_forces_of(types_inner, ratio, noise: bool):
    """Force pass of a fixed 4 µm fluid box with the given particles FLUID_INNER (viscosity ratio C)."""
    import dataclasses

    from warpdld.fluid import choose_parameters
    from warpdld.model import lattice_lengths, make_fluid_box

    params, _, _ = choose_parameters()
    params = dataclasses.replace(params.with_viscosity_ratio(ratio), dt=params.dt, thermal_noise=noise)
    model, state = make_fluid_box(lattice_lengths((8, 8, 8), params.number_density), params, device="cpu", seed=5)
    t = model.particle_type.numpy()
    t[types_inner] = FLUID_INNER
    model.particle_type.assign(t)
    sim = Simulation(model, state, params, device="cpu", seed=2, cell_reorder=False)
    return sim.state.particle_f.numpy().astype(np.float64)


def test_viscosity_contrast_scales_only_inner_inner_pair_friction_and_noise():
    """All-cytosol box: F(C) − F(1) = (s(C) − 1) F_dissipative with s − 1 = (C − 1)/(1 − a) (no noise),
    and with noise the random part grows as √s; a single cytosol particle among solvent has no
    inner–inner pair: forces unchanged."""
    from warpdld.fluid import choose_parameters

    scale = choose_parameters()[0].with_viscosity_ratio(4.0).inner_friction_scale
    everyone = np.arange(512)
    f1 = _pair_forces_of([], 1.0, noise=False)
    f2 = _pair_forces_of(everyone, 2.0, noise=False)
    f5 = _pair_forces_of(everyone, 5.0, noise=False)
    np.testing.assert_allclose(f5 - f1, 4.0 * (f2 - f1), rtol=2e-3, atol=2e-3 * np.abs(f2 - f1).max())
    assert np.abs(f2 - f1).max() > 1.0  # the dissipative part is there
    n1, n4 = _pair_forces_of([], 1.0, noise=True) - f1, _pair_forces_of(everyone, 4.0, noise=True) - _pair_forces_of(everyone, 4.0, noise=False)
    np.testing.assert_allclose(n4, math.sqrt(scale) * n1, rtol=1e-3, atol=1e-3 * np.abs(n1).max())
    lone = _pair_forces_of([7], 5.0, noise=True)
    np.testing.assert_allclose(lone, _pair_forces_of([], 1.0, noise=True), rtol=1e-6, atol=1e-4)


def test_coupling_friction_rate_matches_a_sum_over_a_vertex_lattice():
    """μ_c = Σ_j γ ω(r_j) (e_j·t)²/m for a fluid particle on a flat triangular lattice of vertices of
    area A_v each, t along the membrane, against the closed form."""
    from warpdld.kernels.membrane_coupling import coupling_friction_rate
    gamma, mass, cutoff, k = 121.0, 1.0, 1.0, 1.0
    a = 0.05  # lattice spacing [µm], fine enough for the sum to be the integral
    i, j = np.meshgrid(np.arange(-30, 31), np.arange(-30, 31))
    x, y = a * (i + 0.5 * j), a * np.sqrt(3) / 2 * j
    r = np.hypot(x, y).ravel()
    inside = (r < cutoff) & (r > 0)
    cos2 = (x.ravel()[inside] / r[inside]) ** 2
    direct = gamma * np.sum((1.0 - r[inside] / cutoff) ** k * cos2) / mass
    vertex_area = np.sqrt(3) / 2 * a**2
    assert coupling_friction_rate(gamma, vertex_area, mass, cutoff, k) == pytest.approx(direct, rel=0.01)
