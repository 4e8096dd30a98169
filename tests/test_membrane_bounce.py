"""Bounce-back at moving membrane triangles: the analytic single-triangle bounce with exact momentum
exchange, untouched misses, no particle ever crossing a moving, deforming RBC (open and periodic
row-shifted boxes), inside/outside labelling against float64 references, bitwise reproducibility
independent of the particle order, and the candidates from the Verlet list finding the same crossings
as a test of every triangle."""
import types

import numpy as np
import pytest
import warp as wp

from warpdld.kernels import membrane_bounce as mb
from warpdld.kernels import neighbours as nb
from warpdld.kernels.membrane_bounce import MEMBRANE_MARGIN, MembraneBounce
from warpdld.kernels.particle_types import FLUID_INNER, FLUID_OUTER, MEMBRANE, WALL
from warpdld.rbc_mesh import load_rbc_mesh

wp.config.log_level = wp.LOG_WARNING
DEVICE = "cpu"


def one_replica(n: int) -> wp.array:
    """particle_replica of n particles of a single replica."""
    return wp.zeros(n, dtype=wp.int32, device=DEVICE)


OPEN_BOX = nb.make_box((1000.0, 1000.0, 1000.0), (False, False, False))


@pytest.fixture(scope="module")
def rbc():
    return load_rbc_mesh()


# -- float64 references --------------------------------------------------------------------------
def winding_numbers(points, vertices, triangles, chunk=200):
    """Generalised winding number of a closed mesh at each point (Van Oosterom–Strackee solid angles)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk, None, :]
        A, B, C = a[None] - p, b[None] - p, c[None] - p
        la, lb, lc = (np.linalg.norm(u, axis=2) for u in (A, B, C))
        det = np.einsum("ijk,ijk->ij", A, np.cross(B, C))
        dot = lambda u, w: np.einsum("ijk,ijk->ij", u, w)  # noqa: E731
        den = la * lb * lc + dot(A, B) * lc + dot(A, C) * lb + dot(B, C) * la
        out[s:s + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * np.pi)
    return out


def ray_parity_inside(points, vertices, triangles, direction=(0.5377, 0.8306, 0.1459), chunk=200):
    """Inside by the parity of crossings of a ray (Möller–Trumbore), an independent second reference."""
    d = np.asarray(direction) / np.linalg.norm(direction)
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    out = np.empty(len(points), dtype=bool)
    for s in range(0, len(points), chunk):
        sv = points[s:s + chunk, None, :] - a[None]
        u = np.einsum("ijk,jk->ij", sv, h) / det
        q = np.cross(sv, e1[None])
        v = (q @ d) / det
        t = np.einsum("ijk,jk->ij", q, e2) / det
        out[s:s + chunk] = ((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)).sum(axis=1) % 2 == 1
    return out


def min_image(d, lengths, shift):
    """numpy twin of neighbours.box_displacement for a fully periodic box."""
    d = np.array(d, dtype=np.float64)
    n = np.round(d[:, 0] / lengths[0])
    d[:, 0] -= n * lengths[0]
    d[:, 1] -= n * shift
    d[:, 1] -= np.round(d[:, 1] / lengths[1]) * lengths[1]
    d[:, 2] -= np.round(d[:, 2] / lengths[2]) * lengths[2]
    return d


def wrap(x, lengths, shift):
    """numpy twin of neighbours.wrap_position for a fully periodic box."""
    x = np.array(x, dtype=np.float64)
    n = np.floor(x[:, 0] / lengths[0])
    x[:, 0] -= n * lengths[0]
    x[:, 1] -= n * shift
    x[:, 1] = np.mod(x[:, 1], lengths[1])
    x[:, 2] = np.mod(x[:, 2], lengths[2])
    return x


# -- particle arrays: fluid first, membrane vertices after ----------------------------------------
LIST_CUTOFF, LIST_SKIN = 1.0, 0.2


@wp.kernel
def _list_membrane_pairs(x: wp.array(dtype=wp.vec3), n_fluid: int, box: nb.Box, radius: float, capacity: int,
                         index: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    """Brute-force Verlet list of particle i (minimum image), as full as the real one where the bounce
    reads it: fluid particle i lists a fluid neighbour first (an entry the bounce must skip), then
    every membrane vertex within ``radius``; membrane vertex i lists the next vertex first (skipped
    too), then every fluid particle within ``radius``."""
    i = wp.tid()
    n = x.shape[0]
    lo = n_fluid
    hi = n
    if i < n_fluid:
        index[0, i] = (i + 1) % n_fluid
    else:
        index[0, i] = n_fluid + (i - n_fluid + 1) % (n - n_fluid)
        lo = 0
        hi = n_fluid
    c = int(1)
    for j in range(lo, hi):
        if wp.length(nb.box_displacement(x[i] - x[j], box)) < radius and c < capacity:
            index[c, i] = j
            c += 1
    count[i] = c


def membrane_list(x, n_fluid, box, cutoff=LIST_CUTOFF, capacity=1500):
    """The Verlet list the bounce reads (``index`` [capacity, N], ``count`` [N], ``cutoff``), built at x
    with radius cutoff + skin; pairs of one kind are left out but one (the bounce ignores them)."""
    n = len(x)
    index = wp.zeros((capacity, n), dtype=wp.int32, device=DEVICE)
    count = wp.zeros(n, dtype=wp.int32, device=DEVICE)
    wp.launch(_list_membrane_pairs, n, inputs=[x, n_fluid, box, cutoff + LIST_SKIN, capacity],
              outputs=[index, count], device=DEVICE)
    assert count.numpy().max() < capacity
    return types.SimpleNamespace(index=index, count=count, cutoff=cutoff)


class System:
    """Device arrays of ``n_fluid`` fluid particles followed by the membrane vertices."""

    def __init__(self, fluid_x, fluid_types, vertices, fluid_mass=1.0, vertex_mass=0.7, replica=None,
                 list_cutoff=LIST_CUTOFF):
        self.n_fluid, self.list_cutoff = len(fluid_x), list_cutoff
        n = self.n_fluid + len(vertices)
        types = np.concatenate([fluid_types, np.full(len(vertices), MEMBRANE)]).astype(np.int32)
        mass = np.concatenate([np.full(self.n_fluid, fluid_mass), np.full(len(vertices), vertex_mass)])
        self.mass_np = mass.astype(np.float32)
        self.type = wp.array(types, dtype=wp.int32, device=DEVICE)
        self.replica = wp.array(np.zeros(n, np.int32) if replica is None else replica, dtype=wp.int32, device=DEVICE)
        self.mass = wp.array(self.mass_np, dtype=float, device=DEVICE)
        self.x = wp.array(np.concatenate([fluid_x, vertices]).astype(np.float32), dtype=wp.vec3, device=DEVICE)
        self.x_old = wp.clone(self.x)
        self.v = wp.zeros(n, dtype=wp.vec3, device=DEVICE)

    def step(self, bounce, fluid_v, vertices_new, dt, box=None):
        """Drift the fluid by dt fluid_v (wrapped), move the vertices to vertices_new, bounce (the list
        built at the step's start); returns x (float32) and v (float64) as they were just before the
        bounce."""
        wp.copy(self.x_old, self.x)
        neighbours = membrane_list(self.x_old, self.n_fluid, OPEN_BOX if box is None else box, self.list_cutoff)
        x = self.x.numpy().astype(np.float64)
        v = self.v.numpy()
        v[:self.n_fluid] = fluid_v
        x[:self.n_fluid] += dt * v[:self.n_fluid].astype(np.float64)
        x[self.n_fluid:] = vertices_new
        self.x.assign(x.astype(np.float32))
        self.v.assign(v)
        if box is not None:
            wp.launch(nb.wrap_positions, self.n_fluid, inputs=[box, one_replica(self.n_fluid), self.x[:self.n_fluid]],
                      device=DEVICE)
        x_before, v_before = self.x.numpy().copy(), self.v.numpy().copy()  # numpy() is a view on the CPU
        bounce.bounce(self.type, self.replica, self.mass, self.x_old, self.x, self.v, dt, neighbours)
        return x_before, v_before.astype(np.float64)


# -- 1, 2: single flat triangle --------------------------------------------------------------------
TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # normal +z
DT = 0.1
U_TRI = np.array([0.1, -0.2, 0.5])


def one_triangle(fluid_x, fluid_v, fluid_types, triangles=((0, 1, 2),), vertices=TRI, velocity=U_TRI, replica=None):
    # a 1.4 µm triangle asks for a longer list radius than the 0.4 µm ones of a cell
    system = System(np.asarray(fluid_x, float), np.asarray(fluid_types), vertices, fluid_mass=1.3, replica=replica,
                    list_cutoff=2.0)
    bounce = MembraneBounce(np.asarray(triangles), np.zeros(len(vertices), np.int32), system.n_fluid, OPEN_BOX,
                            DEVICE)
    x_before, v_before = system.step(bounce, np.asarray(fluid_v, float), vertices + DT * velocity, DT)
    return system, bounce, x_before, v_before


@pytest.mark.parametrize("below", [False, True])
def test_particle_crossing_a_moving_triangle_bounces_back_analytically(below):
    sign = -1.0 if below else 1.0
    p0 = np.array([0.2, 0.3, sign * 0.1])
    v = np.array([0.3, 0.1, -sign * 2.0])
    kind = FLUID_INNER if below else FLUID_OUTER
    system, bounce, _, v_before = one_triangle([p0], [v], [kind])
    # relative height z_p - z_tri = ±0.1 ∓ 2 t - 0.5 t → contact at t_c
    t_c = 0.1 / (2.0 + sign * 0.5)
    v_new = 2.0 * U_TRI - v
    contact = p0 + t_c * v
    expected = contact + (DT - t_c) * v_new
    x, v_out = system.x.numpy(), system.v.numpy()
    assert np.allclose(v_out[0], v_new, atol=2e-6)
    assert np.allclose(x[0], expected, atol=2e-6)
    assert sign * (x[0, 2] - DT * U_TRI[2]) > 0.0  # still on its side of the moved triangle
    assert bounce.counters.numpy().tolist() == [1, 0, 0]
    # impulse −Δp split by the barycentric weights of the contact point on the moved triangle
    rel = contact - t_c * U_TRI
    weights = np.array([1.0 - rel[0] - rel[1], rel[0], rel[1]])
    dp = 1.3 * (v_new - v)
    vertex_dp = 0.7 * (v_out[1:] - v_before[1:])
    assert np.allclose(vertex_dp, -weights[:, None] * dp[None], atol=2e-6)
    total = system.mass_np[:, None] * (v_out.astype(np.float64) - v_before)
    assert np.abs(total.sum(axis=0)).max() < 1e-6 * np.abs(dp).max()
    assert not bounce.vertex_impulse_fixed.numpy().any()  # applied and cleared


def test_particles_that_do_not_cross_are_untouched_bitwise():
    cases = [  # (x0, v, type, replica)
        ([1.2, 0.3, 0.1], [0.0, 0.0, -3.0], FLUID_OUTER, 0),  # crosses the plane beyond edge b-c
        ([0.6, 0.6, 0.05], [0.0, 0.0, -3.0], FLUID_OUTER, 0),  # just outside the hypotenuse
        ([0.2, 0.3, 0.2], [1.0, 2.0, 0.5], FLUID_OUTER, 0),  # moves with the plane: parallel
        ([0.2, 0.3, 0.1], [0.0, 0.0, 1.0], FLUID_OUTER, 0),  # moves away
        ([0.2, 0.3, 0.3], [0.0, 0.0, -1.0], FLUID_OUTER, 0),  # stops short of the triangle
        ([0.2, 0.3, 0.1], [0.0, 0.0, -3.0], WALL, 0),  # would cross, but walls never bounce
        ([0.2, 0.3, 0.1], [0.0, 0.0, -3.0], FLUID_OUTER, 1),  # would cross, other replica
    ]
    x0 = [c[0] for c in cases]
    v = [c[1] for c in cases]
    replica = np.concatenate([[c[3] for c in cases], np.zeros(3, np.int32)]).astype(np.int32)
    system, bounce, x_before, v_before = one_triangle(x0, v, [c[2] for c in cases], replica=replica)
    assert np.array_equal(system.x.numpy(), x_before)
    assert np.array_equal(system.v.numpy(), v_before.astype(np.float32))
    assert bounce.counters.numpy().tolist() == [0, 0, 0]


def test_within_the_side_band_the_particle_type_decides_the_side():
    # both start 5e-5 µm below a static triangle (normal +z), inside SIDE_BAND, moving down: the outer
    # particle is one that rounding put a hair past the membrane and is sent back, the inner one is home
    x0 = [[0.2, 0.3, -5e-5], [0.3, 0.2, -5e-5]]
    v = [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]]
    system, bounce, x_before, _ = one_triangle(x0, v, [FLUID_OUTER, FLUID_INNER], velocity=np.zeros(3))
    x, v_out = system.x.numpy(), system.v.numpy()
    assert bounce.counters.numpy().tolist() == [1, 0, 0]
    assert np.allclose(v_out[0], [0.0, 0.0, 1.0]) and x[0, 2] > 0.09  # bounced at s = 0, ends above
    assert np.array_equal(x[1], x_before[1]) and np.array_equal(v_out[1], [0.0, 0.0, -1.0])


def test_second_crossing_falls_back_to_the_contact_point():
    # a static slab: the particle bounces off the floor (z = 0, normal +z) and its second leg would
    # cross a ceiling triangle at z = 0.05 (normal -z)
    vertices = np.vstack([TRI, TRI + [0.0, 0.0, 0.05]])
    system, bounce, _, _ = one_triangle([[0.2, 0.3, 0.02]], [[0.0, 0.0, -1.0]], [FLUID_OUTER],
                                     triangles=((0, 1, 2), (3, 5, 4)), vertices=vertices, velocity=np.zeros(3))
    assert bounce.counters.numpy().tolist() == [1, 1, 0]
    x = system.x.numpy()[0]
    assert np.allclose(x[:2], [0.2, 0.3]) and MEMBRANE_MARGIN <= x[2] < 1.1 * MEMBRANE_MARGIN
    assert np.allclose(system.v.numpy()[0], [0.0, 0.0, 1.0])


# -- 3, 4: a moving, deforming RBC ----------------------------------------------------------------
def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


class CellMotion:
    """Vertices at time t: centre + U t + R(t) (1 + A sin(2π t/T_p)) X0 + fresh jitter each step, with
    R(t) a spin about z times a wobbling tilt about x (the tilt moves the rim normal to itself)."""

    U = np.array([1.0, 0.6, 0.4])
    SPIN, TILT, T_TILT, PULSE, T_PULSE, JITTER = 3.0, 0.15, 0.8, 0.04, 0.5, 0.003

    def __init__(self, rest, centre, seed):
        self.rest, self.centre, self.rng = rest, np.asarray(centre, float), np.random.default_rng(seed)

    def centre_at(self, t):
        return self.centre + self.U * t

    def vertices(self, t):
        r = rotation([0, 0, 1], self.SPIN * t) @ rotation([1, 0, 0], self.TILT * np.sin(2 * np.pi * t / self.T_TILT))
        scale = 1.0 + self.PULSE * np.sin(2 * np.pi * t / self.T_PULSE)
        jitter = self.JITTER * self.rng.standard_normal(self.rest.shape)
        return self.centre_at(t) + scale * self.rest @ r.T + jitter

    def fluid_velocity(self, rel):
        """The cell's translation and spin at relative positions rel, plus thermal noise [µm/τ]."""
        return self.U + self.SPIN * np.cross([0.0, 0.0, 1.0], rel) + 2.0 * self.rng.standard_normal(rel.shape)


def run_cell(rbc, cells, fluid_x, box, lengths=None, shift=0.0, steps=150, dt=0.01, seed=5):
    """Step the fluid and the cells; after every step each particle must keep its inside/outside label
    and the momentum must balance. Returns (bounces, fallbacks, system, motions, labels)."""
    n_cell = len(cells)
    tri = np.concatenate([rbc.triangles + k * rbc.vertex_count for k in range(n_cell)])
    motions = [CellMotion(rbc.vertices, c, seed + k) for k, c in enumerate(cells)]
    vertices = np.concatenate([m.vertices(0.0) for m in motions])
    # vertices move up to 0.13 µm a step here (100 times a real step): a longer list radius
    system = System(fluid_x, np.full(len(fluid_x), FLUID_OUTER), vertices, list_cutoff=1.5)
    bounce = MembraneBounce(tri, np.repeat(np.arange(n_cell), rbc.vertex_count), system.n_fluid, box, DEVICE)
    bounce.label_fluid(system.type, system.replica, system.x)
    labels = system.type.numpy()[:system.n_fluid].copy()
    check = wp.clone(system.type)
    for step in range(steps):
        t = (step + 1) * dt
        x = system.x.numpy()[:system.n_fluid].astype(np.float64)
        centres = np.array([m.centre_at(t - dt) for m in motions])
        rel = x[:, None, :] - centres[None]
        if lengths is not None:
            rel = min_image(rel.reshape(-1, 3), lengths, shift).reshape(rel.shape)
        nearest = np.argmin(np.linalg.norm(rel, axis=2), axis=1)
        v = np.empty_like(x)
        for k, m in enumerate(motions):
            sel = nearest == k
            v[sel] = m.fluid_velocity(rel[sel, k])
        new_vertices = np.concatenate([m.vertices(t) for m in motions])
        _, v_before = system.step(bounce, v, new_vertices, dt, box if lengths is not None else None)
        # momentum given to the fluid is taken from the vertices, exactly up to rounding
        dp = system.mass_np[:, None] * (system.v.numpy().astype(np.float64) - v_before)
        assert np.abs(dp.sum(axis=0)).max() <= 1e-5 * max(1.0, np.abs(dp).sum())
        bounce.label_fluid(check, system.replica, system.x)
        moved = np.flatnonzero(check.numpy()[:system.n_fluid] != labels)
        assert moved.size == 0, f"step {step}: particles {moved[:10]} crossed a membrane"
    counts = bounce.counters.numpy()
    assert counts[2] == 0  # every candidate radius within the list's cutoff
    return int(counts[0]), int(counts[1]), system, motions, labels


def assert_labels_match_float64(system, rbc, motions, labels, lengths=None, shift=0.0):
    """Independent final check: float64 winding number of each cell at the final positions."""
    x = system.x.numpy()[:system.n_fluid].astype(np.float64)
    vertices = system.x.numpy()[system.n_fluid:].astype(np.float64).reshape(len(motions), -1, 3)
    inside = np.zeros(len(x), dtype=bool)
    for verts in vertices:
        centre = verts.mean(axis=0)
        rel = x - centre if lengths is None else min_image(x - centre, lengths, shift)
        inside |= winding_numbers(centre + rel, verts, rbc.triangles) > 0.5
    assert np.array_equal(inside, labels == FLUID_INNER)


def test_no_particle_crosses_a_moving_deforming_rbc(rbc):
    rng = np.random.default_rng(11)
    fluid_x = rng.uniform([-5.0, -5.0, -2.3], [5.0, 5.0, 2.3], (3000, 3)) + [20.0, 30.0, 10.0]
    bounces, fallbacks, system, motions, labels = run_cell(rbc, [[20.0, 30.0, 10.0]], fluid_x, OPEN_BOX)
    inner = int((labels == FLUID_INNER).sum())
    assert 400 < inner < 800  # ~ V_cell / V_sample of 3000
    assert bounces > 1000
    # a second crossing within a step is a real event here, not rounding: a jittered triangle turns fast
    # enough that it can catch the particle it just reflected (seen once in ~4000 bounces with these
    # seeds, confirmed by a float64 brute force); the fallback keeps that particle on its side too
    assert fallbacks <= 1e-3 * bounces
    assert_labels_match_float64(system, rbc, motions, labels)


@pytest.mark.parametrize("shift,lengths,cells", [
    (0.0, (11.0, 10.0, 6.0), [[0.3, 9.6, 5.8]]),
    (3.1, (19.0, 10.0, 6.0), [[18.7, 0.4, 0.2], [9.5, 5.0, 3.0]]),
])
def test_no_particle_crosses_a_cell_straddling_a_periodic_boundary(rbc, shift, lengths, cells):
    box = nb.make_box(lengths, (True, True, True), shift)
    rng = np.random.default_rng(12)
    fluid_x = wrap(rng.uniform(0.0, 1.0, (3000, 3)) * lengths, lengths, shift)
    bounces, fallbacks, system, motions, labels = run_cell(rbc, cells, fluid_x, box, lengths, shift, steps=100)
    assert bounces > 300
    assert fallbacks <= 1e-3 * bounces  # see test_no_particle_crosses_a_moving_deforming_rbc
    x = system.x.numpy()[:system.n_fluid]
    assert np.all((x >= 0.0) & (x < np.asarray(lengths, np.float32)))  # fluid stays wrapped
    assert_labels_match_float64(system, rbc, motions, labels, lengths, shift)


# -- 5: labelling --------------------------------------------------------------------------------
def probe_points(rbc, rng):
    """Points around the cell: a box sample and pairs 0.02 µm either side of the surface at each vertex."""
    v, t = rbc.vertices, rbc.triangles
    face_n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    normal = np.zeros_like(v)
    for k in range(3):
        np.add.at(normal, t[:, k], face_n)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    box_sample = rng.uniform([-4.5, -4.5, -1.8], [4.5, 4.5, 1.8], (3000, 3))
    return np.concatenate([box_sample, v + 0.02 * normal, v - 0.02 * normal])


@pytest.mark.parametrize("shift", [None, 0.0, 2.3])
def test_labelling_matches_float64_winding_number_and_ray_parity(rbc, shift):
    rng = np.random.default_rng(3)
    points = probe_points(rbc, rng)
    reference = winding_numbers(points, rbc.vertices, rbc.triangles) > 0.5
    assert np.array_equal(reference, ray_parity_inside(points, rbc.vertices, rbc.triangles))
    assert 0.1 < reference.mean() < 0.6
    centre = np.array([0.4, 9.7, 0.3])  # in a periodic box the cell straddles three faces
    fluid = points + centre
    box = OPEN_BOX
    if shift is not None:
        lengths = (10.0, 10.0, 5.0)
        box = nb.make_box(lengths, (True, True, True), shift)
        fluid = wrap(fluid, lengths, shift)
    system = System(fluid, np.full(len(points), FLUID_OUTER), rbc.vertices + centre)
    bounce = MembraneBounce(rbc.triangles, np.zeros(rbc.vertex_count, np.int32), system.n_fluid, box, DEVICE)
    bounce.label_fluid(system.type, system.replica, system.x)
    types = system.type.numpy()
    assert np.array_equal(types[:system.n_fluid] == FLUID_INNER, reference)
    assert np.all(types[system.n_fluid:] == MEMBRANE)


# -- 6: reproducibility --------------------------------------------------------------------------
def test_bounce_is_bitwise_reproducible_and_independent_of_particle_order(rbc):
    rng = np.random.default_rng(21)
    v0, tri = rbc.vertices, rbc.triangles
    pick = rng.integers(0, len(tri), 3000)  # particles within 0.1 µm of the surface, many share vertices
    w = rng.dirichlet(np.ones(3), 3000)
    face_n = np.cross(v0[tri[:, 1]] - v0[tri[:, 0]], v0[tri[:, 2]] - v0[tri[:, 0]])
    face_n /= np.linalg.norm(face_n, axis=1)[:, None]
    fluid_x = np.einsum("ij,ijk->ik", w, v0[tri[pick]]) + rng.uniform(-0.1, 0.1, (3000, 1)) * face_n[pick]
    old = rbc.vertices
    new = 1.03 * rbc.vertices @ rotation([1.0, 0.3, 0.0], 0.03).T + [0.02, -0.01, 0.03]
    v = 6.0 * rng.standard_normal(fluid_x.shape)

    def run(order):
        system = System(fluid_x[order], np.full(len(order), FLUID_OUTER), old)
        bounce = MembraneBounce(rbc.triangles, np.zeros(rbc.vertex_count, np.int32), system.n_fluid, OPEN_BOX,
                                DEVICE)
        bounce.label_fluid(system.type, system.replica, system.x)
        system.step(bounce, v[order], new, 0.01)
        back = np.empty(len(order), int)
        back[order] = np.arange(len(order))
        x, vel = system.x.numpy(), system.v.numpy()
        return (np.concatenate([x[:len(order)][back], x[len(order):]]),
                np.concatenate([vel[:len(order)][back], vel[len(order):]]), bounce.counters.numpy())

    identity = np.arange(len(fluid_x))
    first, second = run(identity), run(identity)
    permuted = run(rng.permutation(len(fluid_x)))
    assert first[2][0] > 800
    for a, b, c in zip(first, second, permuted):
        assert np.array_equal(a, b)
        assert np.array_equal(a, c)


# -- 7: candidates from the Verlet list = every triangle tested --------------------------------
@wp.kernel
def _bounce_by_every_triangle(x_old: wp.array(dtype=wp.vec3), x: wp.array(dtype=wp.vec3),
                              v: wp.array(dtype=wp.vec3), n_fluid: int, tri: wp.array2d(dtype=wp.int32),
                              box: nb.Box, dt: float, best_tri: wp.array(dtype=wp.int32),
                              v_new: wp.array(dtype=wp.vec3)):
    """Reference first leg: the earliest crossing over all triangles (no candidate search), and the
    bounced velocity 2 u_w - v there, by the bounce's own arithmetic."""
    i = wp.tid()
    xo = x_old[i]
    path = nb.box_displacement(x[i] - xo, box)
    best_s = float(2.0)
    best_w = wp.vec3(0.0)
    best_tri[i] = -1
    for t in range(tri.shape[0]):
        ia = n_fluid + tri[t, 0]
        ib = n_fluid + tri[t, 1]
        ic = n_fluid + tri[t, 2]
        p0 = xo + mb.lattice_vector(-mb.nearest_image(xo - x_old[ia], box), box)
        s, w, _sigma = mb.triangle_crossing(x_old[ia], x_old[ib], x_old[ic], x[ia], x[ib], x[ic], p0, p0 + path, 1.0,
                                            mb.SIDE_BAND + mb.rounding_length(p0))
        if s >= 0.0 and s < best_s:
            best_s = s
            best_w = w
            best_tri[i] = t
    v_new[i] = v[i]
    t = best_tri[i]
    if t >= 0:
        w = wp.max(best_w, wp.vec3(0.0))
        w = w / (w[0] + w[1] + w[2])
        ia = n_fluid + tri[t, 0]
        ib = n_fluid + tri[t, 1]
        ic = n_fluid + tri[t, 2]
        u = (w[0] * (x[ia] - x_old[ia]) + w[1] * (x[ib] - x_old[ib]) + w[2] * (x[ic] - x_old[ic])) / dt
        v_new[i] = 2.0 * u - v[i]


def test_list_candidates_find_the_crossings_of_every_triangle(rbc):
    """A deforming cell straddling a periodic row-shifted boundary, 3000 particles within 0.1 µm of its
    surface: the particles bounced and their new velocities are bit for bit those of testing every
    triangle (the list, its radius argument and the dedup lose and add nothing)."""
    lengths, shift = (11.0, 10.0, 6.0), 2.3
    box = nb.make_box(lengths, (True, True, True), shift)
    rng = np.random.default_rng(31)
    v0, tri = rbc.vertices + [0.3, 9.6, 5.8], rbc.triangles
    pick = rng.integers(0, len(tri), 3000)
    w = rng.dirichlet(np.ones(3), 3000)
    face_n = np.cross(v0[tri[:, 1]] - v0[tri[:, 0]], v0[tri[:, 2]] - v0[tri[:, 0]])
    face_n /= np.linalg.norm(face_n, axis=1)[:, None]
    fluid_x = wrap(np.einsum("ij,ijk->ik", w, v0[tri[pick]]) + rng.uniform(-0.1, 0.1, (3000, 1)) * face_n[pick],
                   lengths, shift)
    new = (v0 - v0.mean(0)) @ (1.03 * rotation([1.0, 0.3, 0.0], 0.03)).T + v0.mean(0) + [0.02, -0.01, 0.03]
    v = 6.0 * rng.standard_normal(fluid_x.shape)
    system = System(fluid_x, np.full(3000, FLUID_OUTER), v0, list_cutoff=2.0)  # 0.15 µm steps: see run_cell
    bounce = MembraneBounce(tri, np.zeros(rbc.vertex_count, np.int32), system.n_fluid, box, DEVICE)
    bounce.label_fluid(system.type, system.replica, system.x)
    inner = system.type.numpy()[:3000] == FLUID_INNER
    outer = ~inner  # the reference takes every particle as coming from outside: compare those
    x_drift, v_drift = system.step(bounce, v, new, 0.01, box)
    best = wp.zeros(len(x_drift), dtype=wp.int32, device=DEVICE)
    v_ref = wp.zeros(len(x_drift), dtype=wp.vec3, device=DEVICE)
    wp.launch(_bounce_by_every_triangle, 3000,
              inputs=[system.x_old, wp.array(x_drift, dtype=wp.vec3, device=DEVICE),
                      wp.array(v_drift.astype(np.float32), dtype=wp.vec3, device=DEVICE), 3000,
                      wp.array(tri, dtype=wp.int32, device=DEVICE), box, 0.01],
              outputs=[best, v_ref], device=DEVICE)
    hit = best.numpy()[:3000] >= 0
    bounced = np.any(system.v.numpy()[:3000] != v_drift[:3000].astype(np.float32), axis=1)
    assert hit[outer].sum() > 300
    np.testing.assert_array_equal(bounced[outer], hit[outer])
    np.testing.assert_array_equal(system.v.numpy()[:3000][outer & hit], v_ref.numpy()[:3000][outer & hit])
    assert bounce.counters.numpy()[2] == 0
