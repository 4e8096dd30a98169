"""Membrane force terms: F = -grad E (float64, CPU), zero net force and torque, stress-free zero force,
network shear modulus, sphere bending energy, and the fluctuation-dissipation balance of the bond noise."""
import dataclasses
import math

import numpy as np
import pytest
import warp as wp

from warpdld.kernels.membrane_viscosity import viscous_vertex_force
from warpdld.membrane import MembraneModel, MembraneParameters, wlc_spring_constant
from warpdld.rbc_mesh import RBCMesh, load_rbc_mesh
from warpdld.units import K_B, UnitSystem

wp.config.log_level = wp.LOG_WARNING
UNITS = UnitSystem(1e-6, K_B * 300.0, 1.0)
# energy of each term: (which entries of MembraneModel.energies, which force terms, params kept)
TERMS = {
    "wlc": (("wlc",), ("wlc",), {}),
    "bending": (("bending",), ("bending",), {}),
    "area_global": (("area",), ("area_volume",), {"kd": 0.0, "kv": 0.0}),
    "area_local": (("local_area",), ("area_volume",), {"ka": 0.0, "kv": 0.0}),
    "volume": (("volume",), ("area_volume",), {"ka": 0.0, "kd": 0.0}),
}


@pytest.fixture(scope="module")
def mesh():
    return load_rbc_mesh()


@pytest.fixture(scope="module")
def sim_params(mesh):
    sf, tri = mesh.stress_free, mesh.triangles
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    mean_l0 = np.linalg.norm(sf[edges[:, 0]] - sf[edges[:, 1]], axis=1).mean()
    return MembraneParameters().to_sim(UNITS, mean_l0)


def perturbed(mesh, seed=1, scale=0.03):
    """Rest shape with random displacements (µm) so that every term has generic non-zero forces."""
    rng = np.random.default_rng(seed)
    return mesh.vertices + scale * rng.standard_normal(mesh.vertices.shape)


def term_model(mesh, sim_params, term, area0=None, volume0=None):
    _, _, overrides = TERMS[term]
    params = dataclasses.replace(sim_params, **overrides)
    # the constraint terms need A != A0 and V != V0 to have forces: shift the targets by a few %
    return MembraneModel(mesh, params, dtype=wp.float64, area0=area0, volume0=volume0)


def term_energy(model, x, term):
    energies = model.energies(model.positions_from(x))
    return sum(energies[k] for k in TERMS[term][0])


def term_forces(model, x, term):
    xa = model.positions_from(x)
    f = wp.zeros_like(xa)
    model.eval_forces(xa, f, TERMS[term][1])
    return f.numpy().astype(np.float64)


def finite_difference_error(model, x, term, samples=60, h=1e-6, seed=2):
    """max_i |F_i + dE/dx_i| / max_j |F_j| over randomly sampled coordinates."""
    forces = term_forces(model, x, term)
    rng = np.random.default_rng(seed)
    picks = rng.choice(x.size, size=samples, replace=False)
    worst = 0.0
    for flat in picks:
        xp, xm = x.copy(), x.copy()
        xp.flat[flat] += h
        xm.flat[flat] -= h
        grad = (term_energy(model, xp, term) - term_energy(model, xm, term)) / (2 * h)
        worst = max(worst, abs(forces.flat[flat] + grad))
    return worst / np.abs(forces).max(), forces


@pytest.mark.parametrize("term", list(TERMS))
def test_force_is_minus_energy_gradient(mesh, sim_params, term):
    x = perturbed(mesh)
    model = term_model(mesh, sim_params, term, area0=0.97 * 132.9, volume0=0.95 * 90.21)
    rel_err, forces = finite_difference_error(model, x, term)
    assert np.abs(forces).max() > 1e-3
    assert rel_err < 1e-6, f"{term}: max |F + dE/dx| / max|F| = {rel_err:.2e}"


@pytest.mark.parametrize("term", list(TERMS))
def test_zero_net_force_and_torque(mesh, sim_params, term):
    x = perturbed(mesh) + np.array([5.0, -3.0, 2.0])  # off the origin: torque about the origin
    model = term_model(mesh, sim_params, term, area0=0.97 * 132.9, volume0=0.95 * 90.21)
    f = term_forces(model, x, term)
    scale = np.abs(f).sum()
    assert np.abs(f.sum(axis=0)).max() < 1e-10 * scale
    assert np.abs(np.cross(x, f).sum(axis=0)).max() < 1e-10 * scale * np.abs(x).max()


def test_stress_free_shape_has_zero_in_plane_force(mesh, sim_params):
    model = MembraneModel(mesh, sim_params, dtype=wp.float64)
    f_free = term_forces(model, mesh.stress_free, "wlc")
    f_rest = term_forces(model, mesh.vertices, "wlc")
    assert np.abs(f_free).max() < 1e-9 * np.abs(f_rest).max()
    # local areas are also at rest on the stress-free shape
    f_local = term_forces(term_model(mesh, sim_params, "area_local"), mesh.stress_free, "area_local")
    assert np.abs(f_local).max() < 1e-9


def hexagonal_patch(rings: int, spacing: float):
    """Flat hexagon of a triangular lattice: vertices [n, 3] and its triangles (all bond directions equal in number)."""
    index, points = {}, []
    for i in range(-rings, rings + 1):
        for j in range(-rings, rings + 1):
            if abs(i + j) <= rings:
                index[(i, j)] = len(points)
                points.append((spacing * (i + 0.5 * j), spacing * math.sqrt(3) / 2 * j, 0.0))
    tris = []
    for (i, j), a in index.items():
        if (i + 1, j) in index and (i, j + 1) in index:
            tris.append((a, index[(i + 1, j)], index[(i, j + 1)]))
        if (i + 1, j) in index and (i + 1, j - 1) in index:
            tris.append((a, index[(i + 1, j - 1)], index[(i + 1, j)]))
    return np.array(points), np.array(tris, dtype=np.int32)


def patch_wlc_energy(points, edges, length0, params):
    from warpdld.kernels.membrane_moduli import moduli_row
    from warpdld.kernels.membrane_wlc import eval_wlc_energy
    x = wp.array(points, dtype=wp.vec3d, device="cpu")
    out = wp.zeros(len(edges), dtype=wp.float64, device="cpu")
    wp.launch(eval_wlc_energy, len(edges), device="cpu",
              inputs=[x, 0, wp.array(edges, dtype=wp.int32, device="cpu"),
                      wp.array(length0, dtype=wp.float64, device="cpu"),
                      wp.zeros(len(points), dtype=wp.int32, device="cpu"),
                      wp.array([moduli_row(params)], dtype=wp.float64, device="cpu")], outputs=[out])
    return out.numpy().sum()


@pytest.mark.parametrize("shear", ["pure", "simple"])
def test_network_shear_modulus_equals_input(sim_params, shear):
    """Affine small shear of a flat WLC-POW lattice: energy density = 2 mu eps^2 (pure) or mu g^2/2 (simple)."""
    l0 = 0.41
    params = dataclasses.replace(sim_params, ks=wlc_spring_constant(sim_params.shear_modulus, l0, sim_params.x0,
                                                                      sim_params.m))
    points, tris = hexagonal_patch(6, l0)
    edges = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    length0 = np.full(len(edges), l0)
    area_per_bond = math.sqrt(3) / 6 * l0**2  # triangular lattice: 3 bonds per (sqrt(3)/2) l0^2
    e0 = patch_wlc_energy(points, edges, length0, params)
    strain = 1e-3
    grad = np.diag([1 + strain, 1 - strain, 1.0]) if shear == "pure" else np.array(
        [[1, strain, 0], [0, 1, 0], [0, 0, 1.0]])
    density = (patch_wlc_energy(points @ grad.T, edges, length0, params) - e0) / (len(edges) * area_per_bond)
    mu = density / (2 * strain**2) if shear == "pure" else 2 * density / strain**2
    assert mu == pytest.approx(sim_params.shear_modulus, rel=0.02)


def fibonacci_sphere_mesh(n):
    """Near-uniform unit sphere: golden-angle spiral points and their outward convex hull."""
    from scipy.spatial import ConvexHull
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (3 - np.sqrt(5)) * k
    u = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], axis=1)
    tri = ConvexHull(u).simplices.astype(np.int32)
    inward = np.einsum("ij,ij->i", np.cross(u[tri[:, 1]] - u[tri[:, 0]], u[tri[:, 2]] - u[tri[:, 0]]), u[tri[:, 0]]) < 0
    tri[inward] = tri[inward][:, ::-1]
    return u, tri


@pytest.mark.parametrize("c0_normalised, expected_over_kappa",
                         [(0.0, 8 * math.pi), (3.0, 50 * math.pi), (-3.0, 2 * math.pi)])
def test_sphere_bending_energy(c0_normalised, expected_over_kappa):
    """(kappa/2) closed-integral (C1 + C2 - C0)^2 dA with C1 = C2 = -1/R (paper's sign) on a sphere of
    radius R_A, c0 = C0 R_A: 2 pi kappa (2 + c0)^2."""
    unit_sphere, triangles = fibonacci_sphere_mesh(1000)
    area = 132.9
    radius = math.sqrt(area / (4 * math.pi))
    sphere = RBCMesh(vertices=radius * unit_sphere, stress_free=radius * unit_sphere, triangles=triangles)
    params = MembraneParameters(spontaneous_curvature=c0_normalised).to_sim(UNITS, 0.4, area_um2=area)
    model = MembraneModel(sphere, params, dtype=wp.float64)
    energy = model.energies(model.positions_from(sphere.vertices))["bending"]
    assert energy == pytest.approx(expected_over_kappa * params.kappa, rel=0.02)


def bond_set(count, seed):
    """``count`` disjoint bonds with random orientations: particles [2 count, 3], edge arrays, CSR."""
    rng = np.random.default_rng(seed)
    direction = rng.standard_normal((count, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    x = np.empty((2 * count, 3))
    x[0::2] = 0.0
    x[1::2] = -0.4 * direction  # e_ij = (x_i - x_j)/r = +direction
    edges = np.arange(2 * count, dtype=np.int32).reshape(count, 2)
    offsets = np.arange(2 * count + 1, dtype=np.int32)
    vertex_edges = np.repeat(np.arange(count, dtype=np.int32), 2)
    return x, direction, edges, offsets, vertex_edges


@wp.kernel
def _viscous_forces(x: wp.array(dtype=wp.vec3d), v: wp.array(dtype=wp.vec3d), edges: wp.array2d(dtype=wp.int32),
                    offsets: wp.array(dtype=wp.int32), vertex_edges: wp.array(dtype=wp.int32), gamma_t: wp.float64,
                    gamma_c: wp.float64, noise: wp.float64, seed: int, step: int, f: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    f[i] = viscous_vertex_force(x, v, 0, i, edges, offsets, vertex_edges, gamma_t, gamma_c, noise, seed, step, 0)


def viscous_forces(x, v, edges, offsets, vertex_edges, gamma_t, gamma_c, noise, seed, step):
    dev = "cpu"
    xa = wp.array(x, dtype=wp.vec3d, device=dev)
    f = wp.zeros_like(xa)
    wp.launch(_viscous_forces, len(x), device=dev,
              inputs=[xa, wp.array(v, dtype=wp.vec3d, device=dev), wp.array(edges, dtype=wp.int32, device=dev),
                      wp.array(offsets, dtype=wp.int32, device=dev), wp.array(vertex_edges, dtype=wp.int32, device=dev),
                      wp.float64(gamma_t), wp.float64(gamma_c), wp.float64(noise), seed, step], outputs=[f])
    return f.numpy()


def test_bond_noise_obeys_fluctuation_dissipation():
    """<F^R F^R> dt = 2 k_BT (gamma_T 1 + gamma_C e e): along e 2kT(gT + gC), across 2kT gT per direction."""
    count, dt, kT, gamma_t, gamma_c = 4000, 1e-3, 1.0, 3.0, 1.0
    x, e, edges, offsets, vertex_edges = bond_set(count, seed=3)
    along, across = [], []
    for step in range(25):
        f = viscous_forces(x, np.zeros_like(x), edges, offsets, vertex_edges, gamma_t, gamma_c,
                           math.sqrt(2 * kT / dt), seed=11, step=step)
        assert np.array_equal(f[0::2], -f[1::2])  # pair symmetric, bit for bit
        fi = f[0::2]
        par = np.einsum("ij,ij->i", fi, e)
        along.append(par**2)
        across.append((fi**2).sum(axis=1) - par**2)
    along, across = np.mean(along) * dt, np.mean(across) * dt / 2
    assert along == pytest.approx(2 * kT * (gamma_t + gamma_c), rel=0.03)
    assert across == pytest.approx(2 * kT * gamma_t, rel=0.03)


def test_bond_noise_is_reproducible_and_changes_with_step():
    x, _, edges, offsets, vertex_edges = bond_set(50, seed=4)
    args = (x, np.zeros_like(x), edges, offsets, vertex_edges, 1.0, 1.0, 10.0)
    a, b = viscous_forces(*args, seed=5, step=7), viscous_forces(*args, seed=5, step=7)
    c = viscous_forces(*args, seed=5, step=8)
    assert np.array_equal(a, b)
    assert np.abs(a - c).min() > 0.0


def test_dissipative_bond_force():
    x, e, edges, offsets, vertex_edges = bond_set(10, seed=6)
    rng = np.random.default_rng(7)
    v = rng.standard_normal(x.shape)
    gamma_t, gamma_c = 2.0, 0.7
    f = viscous_forces(x, v, edges, offsets, vertex_edges, gamma_t, gamma_c, 0.0, seed=0, step=0)
    v_ij = v[0::2] - v[1::2]
    expected = -gamma_t * v_ij - gamma_c * np.einsum("ij,ij->i", v_ij, e)[:, None] * e
    np.testing.assert_allclose(f[0::2], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(f[1::2], -f[0::2])


def test_float32_matches_float64_and_replicas_are_independent(mesh, sim_params):
    """Production path: float32 forces equal float64 ones to float32 accuracy; several cells at a vertex
    offset inside a larger particle array each get the forces of a lone cell."""
    x = perturbed(mesh)
    lone = MembraneModel(mesh, sim_params, dtype=wp.float64, area0=0.97 * 132.9, volume0=0.95 * 90.21)
    xa = lone.positions_from(x)
    f64 = wp.zeros_like(xa)
    lone.eval_forces(xa, f64)
    f64 = f64.numpy()
    offset, cells = 7, 3
    batch = MembraneModel(mesh, sim_params, cell_count=cells, vertex_offset=offset, dtype=wp.float32,
                          area0=0.97 * 132.9, volume0=0.95 * 90.21)
    shifts = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 80.0, -20.0]])
    particles = np.zeros((offset + cells * len(x) + 5, 3))
    for c in range(cells):
        particles[offset + c * len(x): offset + (c + 1) * len(x)] = x + shifts[c]
    pa = wp.array(particles, dtype=wp.vec3f, device="cpu")
    f32 = wp.zeros_like(pa)
    batch.eval_forces(pa, f32)
    f32 = f32.numpy()
    assert np.all(f32[:offset] == 0) and np.all(f32[offset + cells * len(x):] == 0)
    for c in range(cells):
        block = f32[offset + c * len(x): offset + (c + 1) * len(x)]
        assert np.abs(block - f64).max() < 2e-3 * np.abs(f64).max()


def test_per_cell_moduli_each_cell_equals_its_single_cell_run(mesh, sim_params):
    """Two cells in one launch with different µ (κ, k_a, k_d, k_v scaled with it, as the Ca rule
    does) and membrane viscosity: each cell's forces and energies are bit for bit those of a model of
    that cell alone (dissipative bond forces only: the bond noise is keyed on the bond id)."""
    physical = MembraneParameters(membrane_viscosity=0.02)
    sf, tri = mesh.stress_free, mesh.triangles
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    mean_l0 = np.linalg.norm(sf[edges[:, 0]] - sf[edges[:, 1]], axis=1).mean()
    per_cell = [physical.with_shear_modulus(mu).to_sim(UNITS, mean_l0) for mu in (4.67, 93.4)]
    assert per_cell[1].kappa == pytest.approx(20.0 * per_cell[0].kappa)
    x = perturbed(mesh)
    v = np.random.default_rng(2).standard_normal((2 * len(x), 3))
    targets = dict(area0=0.97 * 132.9, volume0=0.95 * 90.21)

    def run(model, xs, vs):
        xa, va = model.positions_from(xs), model.positions_from(vs)
        f = wp.zeros_like(xa)
        model.eval_forces(xa, f, viscous=(va, 1e-3, 4, 9, False))
        energies = model.energies(xa)
        return f.numpy(), model.vertex_energy.numpy().copy(), energies

    f_batch, e_batch, _ = run(MembraneModel(mesh, per_cell, cell_count=2, dtype=wp.float64, **targets),
                              np.concatenate([x, x]), v)
    n = len(x)
    for c in range(2):
        f_lone, e_lone, _ = run(MembraneModel(mesh, per_cell[c], dtype=wp.float64, **targets), x, v[c * n:(c + 1) * n])
        np.testing.assert_array_equal(f_batch[c * n:(c + 1) * n], f_lone)
        np.testing.assert_array_equal(e_batch[c * n:(c + 1) * n], e_lone)
    assert e_batch[n:].sum() == pytest.approx(20.0 * e_batch[:n].sum(), rel=1e-9)  # bending energy ∝ κ
