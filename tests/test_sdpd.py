"""SDPD kernels: normalisation, F = −∇W/r, pair-symmetric noise, momentum conservation of one force
pass, reproducibility and bit-exact resume, parameter choice."""
import dataclasses

import numpy as np
import pytest
import warp as wp

from warpdld.fluid import choose_parameters
from warpdld.kernels.pair_random import draw_pair_normals
from warpdld.kernels.sdpd_smoothing import KERNEL_KINDS, smoothing_f, smoothing_w
from warpdld.model import lattice_lengths, make_fluid_box, make_model, make_state
from warpdld.simulation import Simulation

DEVICE = "cpu"


@wp.kernel
def _eval_kernel(kind: int, h: float, r: wp.array(dtype=float), w: wp.array(dtype=float),
                 f: wp.array(dtype=float)):
    i = wp.tid()
    w[i] = smoothing_w(kind, r[i], h)
    f[i] = smoothing_f(kind, r[i], h)


def _kernel_on(kind, h, r):
    ra = wp.array(r.astype(np.float32), dtype=float, device=DEVICE)
    w = wp.zeros_like(ra)
    f = wp.zeros_like(ra)
    wp.launch(_eval_kernel, len(r), inputs=[KERNEL_KINDS[kind], h, ra, w, f], device=DEVICE)
    return w.numpy().astype(np.float64), f.numpy().astype(np.float64)


@pytest.mark.parametrize("kind", sorted(KERNEL_KINDS))
@pytest.mark.parametrize("h", [1.0, 1.7])
def test_kernel_normalisation_and_second_moment(kind, h):
    r = np.linspace(0.0, 1.1 * h, 20001)
    w, f = _kernel_on(kind, h, r)
    assert np.trapezoid(4 * np.pi * r**2 * w, r) == pytest.approx(1.0, rel=2e-4)
    assert np.trapezoid(4 * np.pi * r**4 * f, r) == pytest.approx(3.0, rel=2e-4)
    assert w[r >= h].max() == 0.0 and f[r >= h].max() == 0.0


@pytest.mark.parametrize("kind", sorted(KERNEL_KINDS))
def test_f_is_minus_dw_dr_over_r(kind):
    h, eps = 1.3, 1e-3
    r = np.linspace(0.05, 0.95, 50) * h
    wp_, _ = _kernel_on(kind, h, r + eps)
    wm, _ = _kernel_on(kind, h, r - eps)
    _, f = _kernel_on(kind, h, r)
    np.testing.assert_allclose(-(wp_ - wm) / (2 * eps) / r, f, rtol=2e-3, atol=1e-3 * f.max())


def test_pair_noise_symmetric_and_standard_normal():
    n = 100_000
    rng = np.random.default_rng(0)
    a = wp.array(rng.integers(0, 2**31 - 1, n).astype(np.int32), device=DEVICE)
    b = wp.array(rng.integers(0, 2**31 - 1, n).astype(np.int32), device=DEVICE)
    out = [wp.zeros(n, dtype=wp.vec3, device=DEVICE) for _ in range(3)]
    wp.launch(draw_pair_normals, n, inputs=[wp.uint32(9), 4, a, b], outputs=[out[0]], device=DEVICE)
    wp.launch(draw_pair_normals, n, inputs=[wp.uint32(9), 4, b, a], outputs=[out[1]], device=DEVICE)
    wp.launch(draw_pair_normals, n, inputs=[wp.uint32(9), 5, a, b], outputs=[out[2]], device=DEVICE)
    z, z_swapped, z_next = (o.numpy().astype(np.float64) for o in out)
    assert np.array_equal(z, z_swapped)
    se = 1.0 / np.sqrt(n)
    assert np.abs(z.mean(0)).max() < 5 * se
    assert np.abs(z.var(0) - 1.0).max() < 5 * np.sqrt(2) * se
    assert np.abs((z**4).mean(0) - 3.0).max() < 5 * np.sqrt(96) * se  # Gaussian kurtosis
    c = np.corrcoef(np.concatenate([z, z_next], 1).T)
    assert np.abs(c - np.eye(6)).max() < 5 * se  # independent components and steps


def _open_cluster(spin, seed=3, pressure=True):
    params, _, _ = choose_parameters(spin=spin)
    if not pressure:  # friction and noise only: Σ|f| then measures the non-central terms
        params = dataclasses.replace(params, p0=0.0, b=0.0)
    rng = np.random.default_rng(seed)
    x = rng.uniform(4.0, 7.0, (300, 3))
    v = rng.normal(0, 1, x.shape)
    w = rng.normal(0, 3, x.shape)
    model = make_model(np.zeros(len(x), np.int32), params.mass, params.inertia, (11.0, 11.0, 11.0),
                       (False, False, False), device=DEVICE)
    return Simulation(model, make_state(x, v, w, DEVICE), params, device=DEVICE, seed=seed), params


def _net_momenta(sim):
    x, f, t = (a.numpy().astype(np.float64) for a in
               (sim.state.particle_x, sim.state.particle_f, sim.state.particle_torque))
    return f.sum(0), (np.cross(x - x.mean(0), f) + t).sum(0), np.abs(f).sum(0)


def test_one_force_pass_conserves_linear_and_angular_momentum():
    sim, _ = _open_cluster(spin=True)
    net_f, net_l, scale = _net_momenta(sim)
    assert np.abs(net_f).max() < 1e-5 * scale.max()
    assert np.abs(net_l).max() < 1e-5 * 3.0 * scale.max()
    # plain SDPD: the non-central friction does not conserve angular momentum (the check can fail)
    sim, _ = _open_cluster(spin=False, pressure=False)
    net_f, net_l, scale = _net_momenta(sim)
    assert np.abs(net_f).max() < 1e-5 * scale.max()
    assert np.abs(net_l).max() > 1e-3 * scale.max()


def test_pair_force_antisymmetric_for_two_particles():
    params, _, _ = choose_parameters()
    x = np.array([[5.0, 5.0, 5.0], [5.3, 5.2, 4.9]])
    model = make_model(np.zeros(2, np.int32), params.mass, params.inertia, (11.0,) * 3, (False,) * 3,
                       device=DEVICE)
    sim = Simulation(model, make_state(x, [[1, 0, 0], [0, -1, 2]], [[0, 0, 5], [1, 0, 0]], DEVICE), params,
                     device=DEVICE, seed=1, cell_reorder=False)
    f = sim.state.particle_f.numpy().astype(np.float64)
    assert np.abs(f[0]).max() > 0
    np.testing.assert_allclose(f[0], -f[1], rtol=1e-6)
    t = sim.state.particle_torque.numpy()
    np.testing.assert_allclose(t[0], t[1], rtol=1e-6)  # N_ij = N_ji


def _small_box(seed, skin=1e-4):
    params, _, _ = choose_parameters()
    params = dataclasses.replace(params, skin=skin)  # tiny skin: rebuilds (with reordering) every few steps
    model, state = make_fluid_box(lattice_lengths((6, 6, 6), params.number_density), params, device=DEVICE,
                                  seed=1)
    return Simulation(model, state, params, device=DEVICE, seed=seed)


def _snapshot(sim):
    return sim.particle_arrays_in_id_order("particle_x", "particle_v", "particle_omega")


def test_same_seed_is_bitwise_reproducible_and_resume_equals_uninterrupted():
    a, b = _small_box(5), _small_box(5)
    a.run(30)
    b.run(15)
    saved = b.state_dict()
    b.run(15)
    assert a.neighbours.builds > 2
    for u, v in zip(_snapshot(a), _snapshot(b)):
        assert np.array_equal(u, v)
    c = _small_box(5)
    c.load_state_dict(saved)
    c.run(15)
    for u, v in zip(_snapshot(a), _snapshot(c)):
        assert np.array_equal(u, v)
    d = _small_box(6)
    d.run(30)
    assert not np.array_equal(_snapshot(a)[1], _snapshot(d)[1])


def test_short_run_keeps_temperature_near_kT():
    sim = _small_box(8, skin=0.2)
    sim.run(300)
    v = sim.state.particle_v.numpy().astype(np.float64)
    w = sim.state.particle_omega.numpy().astype(np.float64)
    n = len(v)
    # one snapshot of n particles: standard error sqrt(2/(3n)) = 3.5 %
    assert (v**2).mean() * sim.params.mass == pytest.approx(1.0, abs=5 * np.sqrt(2 / (3 * n)))
    assert (w**2).mean() * sim.params.inertia == pytest.approx(1.0, abs=5 * np.sqrt(2 / (3 * n)))


def test_choose_parameters_meets_paper_limits():
    params, units, report = choose_parameters(u_target_um_s=2000.0, length_scale_um=10.0)
    u = report["u_max_sim"]
    assert u / params.sound_speed == pytest.approx(report["mach"]) and report["mach"] < 0.01
    re = params.mass * params.number_density * 10.0 * u / params.eta
    assert re == pytest.approx(report["reynolds"]) and re < 0.3
    assert u * units.velocity_m_s == pytest.approx(2000e-6, rel=1e-9)
    assert params.eta * units.viscosity_Pas == pytest.approx(1.2e-3, rel=1e-9)
    assert params.dt <= min(report["dt_limits"].values())


def _launch_pair_passes(sim, density_kernel, force_kernel):
    """(density, pressure terms, f, torque) of one density + force pass with the given kernels on the
    simulation's current state (fresh output arrays)."""
    m, s, p, nb = sim.model, sim.state, sim.params, sim.neighbours
    n = m.particle_count
    out = [wp.zeros(n, dtype=float, device=DEVICE), wp.zeros(n, dtype=wp.vec2, device=DEVICE),
           wp.zeros(n, dtype=wp.vec3, device=DEVICE), wp.zeros(n, dtype=wp.vec3, device=DEVICE)]
    wp.launch(density_kernel, n, inputs=[s.particle_x, m.particle_type, m.particle_replica, m.replica_active,
                                         sim._no_wall_pressure, m.box, sim.membrane_first, KERNEL_KINDS[p.kernel],
                                         p.cutoff, sim.replica_density_ref, p.p0, p.alpha, p.b, nb.index, nb.count],
              outputs=out[:2], device=DEVICE)
    wp.launch(force_kernel, n, inputs=[s.particle_x, s.particle_v, s.particle_omega, m.particle_id, m.particle_type,
                                       m.particle_replica, sim.replica_seed, m.replica_active, sim.replica_contrast,
                                       out[1], m.box, sim.coefficients, sim.membrane_first,
                                       s.step_counter, nb.index, nb.count], outputs=out[2:], device=DEVICE)
    return [a.numpy() for a in out]


@pytest.mark.parametrize("contrast", [False, True])
def test_specialised_kernels_bitwise_equal_generic(contrast):
    """A scene without cells: the kernels with the membrane branches (and, without a contrast, the
    contrast branch) compiled out give the generic kernels' bits, in one pass and over steps with
    rebuilds and reordering."""
    from warpdld import simulation as simulation_module
    from warpdld.kernels.sdpd_density import compute_density
    from warpdld.kernels.sdpd_forces import eval_sdpd_forces, sdpd_kernels

    params, _, _ = choose_parameters()
    params = dataclasses.replace(params, skin=0.05)  # rebuilds every few steps
    if contrast:  # half the particles cytosol of 3 × the viscosity: the inner–inner pair scale is used
        params = params.with_viscosity_ratio(3.0)

    def box(generic):
        model, state = make_fluid_box(lattice_lengths((6, 6, 6), params.number_density), params, device=DEVICE,
                                      seed=1)
        if contrast:
            types = model.particle_type.numpy()
            types[::2] = 1
            model.particle_type.assign(types)
        chooser = simulation_module.sdpd_kernels
        try:
            if generic:
                simulation_module.sdpd_kernels = lambda *a, **k: (compute_density, eval_sdpd_forces)
            return Simulation(model, state, params, device=DEVICE, seed=4)
        finally:
            simulation_module.sdpd_kernels = chooser

    special = sdpd_kernels(has_membrane=False, has_contrast=contrast)
    assert special[1] is not eval_sdpd_forces
    a, b = box(generic=True), box(generic=False)
    assert (a._force_kernel, b._force_kernel) == (eval_sdpd_forces, special[1])
    a.run(10)
    generic_out = _launch_pair_passes(a, compute_density, eval_sdpd_forces)
    special_out = _launch_pair_passes(a, *special)
    assert np.abs(generic_out[2]).max() > 0
    for g, s in zip(generic_out, special_out):
        assert np.array_equal(g, s)
    if contrast:  # the check has teeth: compiling the contrast out here changes the forces
        assert not np.array_equal(generic_out[2], _launch_pair_passes(a, *sdpd_kernels(False, False))[2])
    a.run(10)
    b.run(20)
    assert a.neighbours.builds > 1
    for u, v in zip(_snapshot(a), _snapshot(b)):
        assert np.array_equal(u, v)


def _midpoint_cluster(seed=3, friction_courant=2.0, iterations=None):
    """Open cluster, friction and noise only (no pressure), stepped with the midpoint friction scheme."""
    from warpdld.validate.fluid import make_simulation

    params, _, _ = choose_parameters(friction_scheme="midpoint", friction_courant=friction_courant)
    params = dataclasses.replace(params, p0=0.0, b=0.0)
    if iterations is not None:
        params = dataclasses.replace(params, friction_iterations=iterations)
    rng = np.random.default_rng(seed)
    x = rng.uniform(4.0, 7.0, (300, 3))
    v = rng.normal(0, 1, x.shape)
    w = rng.normal(0, 1 / np.sqrt(params.inertia), x.shape)
    model = make_model(np.zeros(len(x), np.int32), params.mass, params.inertia, (11.0,) * 3, (False,) * 3,
                       device=DEVICE)
    return make_simulation(model, make_state(x, v, w, DEVICE), params, device=DEVICE, seed=seed), params


def _momenta(sim, params):
    x, v, w = (a.numpy().astype(np.float64) for a in
               (sim.state.particle_x, sim.state.particle_v, sim.state.particle_omega))
    return (params.mass * v.sum(0), (params.mass * np.cross(x, v)).sum(0) + params.inertia * w.sum(0),
            params.mass * np.abs(v).sum(), (params.mass * np.abs(np.cross(x, v))).sum())


def test_midpoint_friction_conserves_linear_and_angular_momentum():
    sim, params = _midpoint_cluster()
    p0, l0, _, _ = _momenta(sim, params)
    sim.run(10)
    p1, l1, p_scale, l_scale = _momenta(sim, params)
    v = sim.state.particle_v.numpy()
    assert 0.5 < (v**2).mean() * params.mass < 2.0  # thermal, not frozen, not blown up
    assert np.abs(p1 - p0).max() < 1e-6 * p_scale
    assert np.abs(l1 - l0).max() < 1e-6 * l_scale


def test_the_step_refuses_a_friction_scheme_it_does_not_integrate():
    """Simulation integrates DPD-VV alone: midpoint parameters must not run silently as DPD-VV."""
    params, _, _ = choose_parameters(friction_scheme="midpoint")
    model = make_model(np.zeros(2, np.int32), params.mass, params.inertia, (11.0,) * 3, (False,) * 3,
                       device=DEVICE)
    state = make_state(np.array([[5.0, 5.0, 5.0], [5.3, 5.2, 4.9]]), np.zeros((2, 3)), np.zeros((2, 3)), DEVICE)
    with pytest.raises(ValueError, match="midpoint"):
        Simulation(model, state, params, device=DEVICE)


def test_pair_friction_of_field_is_pair_antisymmetric():
    """F_ij = −F_ji and N_ij = N_ji for the friction of a field (the Chebyshev steps) and for the friction
    part of the split force pass."""
    from warpdld.kernels.sdpd_friction import pair_friction_of_field
    from warpdld.validate.fluid import make_simulation

    params, _, _ = choose_parameters(friction_scheme="midpoint")
    x = np.array([[5.0, 5.0, 5.0], [5.3, 5.2, 4.9]])
    model = make_model(np.zeros(2, np.int32), params.mass, params.inertia, (11.0,) * 3, (False,) * 3,
                       device=DEVICE)
    sim = make_simulation(model, make_state(x, [[1, 0, 0], [0, -1, 2]], [[0, 0, 5], [1, 0, 0]], DEVICE), params,
                          device=DEVICE, seed=1, cell_reorder=False)
    f_fric, t_fric = (a.numpy().astype(np.float64) for a in (sim.friction.f_fric, sim.friction.torque_fric))
    assert np.abs(f_fric[0]).max() > 0 and np.abs(t_fric[0]).max() > 0
    np.testing.assert_allclose(f_fric[0], -f_fric[1], rtol=1e-6)
    np.testing.assert_allclose(t_fric[0], t_fric[1], rtol=1e-6)
    f, t = (wp.zeros(2, dtype=wp.vec3, device=DEVICE) for _ in range(2))
    wp.launch(pair_friction_of_field, 2, inputs=[sim.state.particle_x, sim.state.particle_v, sim.state.particle_omega,
                                                 sim.pressure_terms, model.particle_replica, sim.replica_contrast,
                                                 model.box, sim.coefficients, 2,
                                                 sim.neighbours.index, sim.neighbours.count],
              outputs=[f, t], device=DEVICE)
    f, t = f.numpy().astype(np.float64), t.numpy().astype(np.float64)
    assert np.abs(f[0]).max() > 0
    np.testing.assert_allclose(f[0], -f[1], rtol=1e-6)
    np.testing.assert_allclose(t[0], t[1], rtol=1e-6)


def test_chebyshev_steps_solve_the_midpoint_equation():
    """With enough Chebyshev steps the friction update Δq solves (M + ½dt Γ) Δq = dt (F^D + F^R):
    the residual, evaluated with an independent friction pass on Δq, falls as the steps grow."""
    from warpdld.fluid import PairFrictionUpdate, friction_spectrum_max
    from warpdld.kernels.sdpd_friction import pair_friction_of_field

    residuals = []
    for iterations in (1, 3, 30):
        sim, params = _midpoint_cluster(iterations=iterations, friction_courant=1.5)
        sim.run(3)
        # this random cluster has no correlation hole: bound its own spectrum (power iteration)
        ratio = 1.05 * friction_spectrum_max(sim) / params.friction_rate
        assert ratio > 1.0
        sim.friction = PairFrictionUpdate(params, sim.model.particle_count, DEVICE, spectrum_ratio=ratio)
        sim.run(1)
        v_before, w_before = sim.state.particle_v.numpy().copy(), sim.state.particle_omega.numpy().copy()
        rhs_v = params.dt / params.mass * sim.friction.f_fric.numpy().astype(np.float64)
        rhs_w = params.dt / params.inertia * sim.friction.torque_fric.numpy().astype(np.float64)
        sim.friction.apply(sim)  # one more update from the same right-hand side
        dq = [sim.state.particle_v.numpy() - v_before, sim.state.particle_omega.numpy() - w_before]
        f, t = (wp.zeros(len(v_before), dtype=wp.vec3, device=DEVICE) for _ in range(2))
        wp.launch(pair_friction_of_field, len(v_before),
                  inputs=[sim.state.particle_x, wp.array(dq[0], dtype=wp.vec3, device=DEVICE),
                          wp.array(dq[1], dtype=wp.vec3, device=DEVICE), sim.pressure_terms,
                          sim.model.particle_replica, sim.replica_contrast, sim.model.box, sim.coefficients,
                          sim.membrane_first, sim.neighbours.index, sim.neighbours.count],
                  outputs=[f, t], device=DEVICE)
        res_v = dq[0] - 0.5 * params.dt / params.mass * f.numpy() - rhs_v
        res_w = dq[1] - 0.5 * params.dt / params.inertia * t.numpy() - rhs_w
        residuals.append(np.sqrt((params.mass * res_v**2).sum() + (params.inertia * res_w**2).sum())
                         / np.sqrt((params.mass * rhs_v**2).sum() + (params.inertia * rhs_w**2).sum()))
    assert residuals[0] > residuals[1] > residuals[2]
    assert residuals[2] < 1e-3, residuals


def test_time_step_of_the_paper_cell_and_added_friction():
    """The default design (Re 0.25, Ma 0.008 at u_max, fc 1.5) meets the paper's bounds and gives at
    most 1.5e5 steps per post passage of the paper's cell (λ = 35 µm, G = 10 µm, U_ave/u_max = 0.238
    measured); an added explicit friction (a cell's coupling) shortens dt so that the sum of the rates
    stays at the added-friction Courant number, never lengthening the fluid's own dt."""
    from warpdld.fluid import ADDED_FRICTION_COURANT, FRICTION_COURANT

    params, _, report = choose_parameters(eta_phys_Pas=1e-3, temperature_K=300.0, u_target_um_s=1000.0,
                                          length_scale_um=10.0)
    assert report["reynolds"] < 0.3 and report["mach"] < 0.01
    assert params.friction_rate * params.dt == pytest.approx(FRICTION_COURANT)
    assert params.dt < report["dt_limits"]["sound"]
    steps_per_passage = 35.0 / (0.238 * 1000.0) / report["dt_s"]
    assert steps_per_passage <= 1.5e5
    slower = params.with_added_friction(0.5 * params.friction_rate)
    assert (params.friction_rate + 0.5 * params.friction_rate) * slower.dt == pytest.approx(ADDED_FRICTION_COURANT)
    assert params.with_added_friction(0.1 * params.friction_rate).dt == params.dt  # 1.65 < 1.8: the fluid binds
    assert params.with_added_friction(0.0).dt == params.dt
