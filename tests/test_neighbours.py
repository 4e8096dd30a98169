"""Neighbour search: exact pair sets vs an independent float64 reference, rebuild criterion, wrapping."""
import numpy as np
import pytest
import warp as wp

from warpdld.kernels import neighbours as nb
from warpdld.kernels.particle_types import FLUID_OUTER, WALL
from warpdld.validate import get_case
from warpdld.validate.neighbours import _list_pairs, _reference_pairs

DEVICE = "cpu"


def one_replica(n: int) -> wp.array:
    """particle_replica of n particles of a single replica."""
    return wp.zeros(n, dtype=wp.int32, device=DEVICE)


def _setup(n, L, periodic, shift, rc, skin, seed=3, capacity=0):
    rng = np.random.default_rng(seed)
    box = nb.make_box(L, periodic, shift)
    x = wp.array(rng.uniform(0, 1, (n, 3)).astype(np.float32) * np.array(L, np.float32), dtype=wp.vec3,
                 device=DEVICE)
    types = wp.full(n, FLUID_OUTER, dtype=wp.int32, device=DEVICE)
    vl = nb.VerletList(n, box, rc, skin, DEVICE, capacity=capacity)
    vl.fit_capacity(x, types)
    return box, x, types, vl


def test_validation_case_quick_has_no_missed_or_spurious_pairs():
    rows = get_case("neighbours")(DEVICE, True)
    assert len(rows) == 24
    assert all(r.passed and r.measured == 0 for r in rows)
    assert {r.extra["row_shift_um"] for r in rows} >= {0.0, 2.4}
    assert sum(r.extra["pairs"] for r in rows) > 100_000


def test_reference_detects_a_dropped_pair():
    L, per, shift, rc = (5.1, 4.7, 4.3), (True, True, True), 1.9, 1.2
    _, x, _, vl = _setup(600, L, per, shift, rc, 0.0)
    ref, border = _reference_pairs(x.numpy(), L, per, shift, rc)
    got = np.setdiff1d(_list_pairs(vl), border)
    assert np.array_equal(got, ref)
    assert len(np.setdiff1d(ref, got[1:])) == 1


def test_capacity_grows_on_overflow():
    L, per, rc = (5.0, 5.0, 5.0), (True, True, True), 1.2
    _, x, _, vl = _setup(1000, L, per, 0.0, rc, 0.0, capacity=4)
    assert vl.capacity >= int(vl.count.numpy().max())
    ref, border = _reference_pairs(x.numpy(), L, per, 0.0, rc)
    assert np.array_equal(np.setdiff1d(_list_pairs(vl), border), ref)


def test_rebuild_criterion_half_skin():
    L, per, shift, rc, skin = (6.0, 6.0, 6.0), (True, True, False), 2.0, 1.0, 0.4
    box, x, types, vl = _setup(1500, L, per, shift, rc, skin)
    rng = np.random.default_rng(5)
    x0 = x.numpy()
    # every particle moves just under skin/2 in a random direction: list still complete at rc
    d = rng.normal(size=x0.shape)
    d *= (0.49 * skin / np.linalg.norm(d, axis=1))[:, None]
    moved = x0 + d.astype(np.float32)
    moved[:, 2] = np.clip(moved[:, 2], 0.0, L[2] * 0.999)
    xm = wp.array(moved, dtype=wp.vec3, device=DEVICE)
    wp.launch(nb.wrap_positions, len(moved), inputs=[box, one_replica(len(moved)), xm], device=DEVICE)
    assert not vl.needs_rebuild(xm)
    ref, _ = _reference_pairs(xm.numpy(), L, per, shift, rc)
    assert len(np.setdiff1d(ref, _list_pairs(vl))) == 0
    # one particle beyond skin/2 trips the flag
    moved[0] = x0[0] + np.array([0.51 * skin, 0.0, 0.0], np.float32)
    xm2 = wp.array(moved, dtype=wp.vec3, device=DEVICE)
    wp.launch(nb.wrap_positions, len(moved), inputs=[box, one_replica(len(moved)), xm2], device=DEVICE)
    assert vl.needs_rebuild(xm2)


def test_wrap_carries_row_shift_and_walls_get_no_list():
    box = nb.make_box((10.0, 8.0, 5.0), (True, True, False), 3.0)
    x = wp.array(np.array([[10.5, 1.0, 2.0], [-0.5, 7.5, 2.0], [4.0, 4.0, 2.0]], np.float32), dtype=wp.vec3,
                 device=DEVICE)
    wp.launch(nb.wrap_positions, 3, inputs=[box, one_replica(3), x], device=DEVICE)
    got = x.numpy()
    # leaving through x = Lx re-enters at x - Lx with y - shift (wrapped); through x = 0, y + shift
    np.testing.assert_allclose(got[0], [0.5, (1.0 - 3.0) % 8.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(got[1], [9.5, (7.5 + 3.0) % 8.0, 2.0], atol=1e-5)
    types = wp.array(np.array([FLUID_OUTER, WALL, FLUID_OUTER], np.int32), dtype=wp.int32, device=DEVICE)
    vl = nb.VerletList(3, box, 3.0, 0.0, DEVICE)
    vl.fit_capacity(x, types)
    assert vl.count.numpy()[1] == 0


@pytest.mark.parametrize("shift", [0.0, 2.5])
def test_box_displacement_matches_explicit_images(shift):
    L = np.array([7.0, 6.0, 5.0])
    box = nb.make_box(L, (True, True, True), shift)
    rng = np.random.default_rng(11)
    a = rng.uniform(0, 1, (400, 3)) * L
    b = rng.uniform(0, 1, (400, 3)) * L

    @wp.kernel
    def disp(a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3), box: nb.Box, out: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        out[i] = nb.box_displacement(a[i] - b[i], box)

    out = wp.zeros(400, dtype=wp.vec3, device=DEVICE)
    wp.launch(disp, 400, inputs=[wp.array(a, dtype=wp.vec3, device=DEVICE), wp.array(b, dtype=wp.vec3, device=DEVICE),
                                 box], outputs=[out], device=DEVICE)
    imgs = np.array([[i * L[0], i * shift + j * L[1], k * L[2]] for i in (-1, 0, 1) for j in (-2, -1, 0, 1, 2)
                     for k in (-1, 0, 1)])
    d = a[:, None, :] - b[:, None, :] - imgs[None]
    best = np.linalg.norm(d, axis=2).min(axis=1)
    short = best < 0.5 * L.min()  # the minimum image is defined for |d| < L/2
    np.testing.assert_allclose(np.linalg.norm(out.numpy(), axis=1)[short], best[short], atol=1e-4)


def test_replicas_have_their_own_cells_and_never_pair():
    L, per, shift, rc = (5.3, 4.9, 4.4), (True, True, True), 1.3, 1.1
    rng = np.random.default_rng(2)
    one = rng.uniform(0, 1, (500, 3)).astype(np.float32) * np.array(L, np.float32)
    two = rng.uniform(0, 1, (500, 3)).astype(np.float32) * np.array(L, np.float32)
    box = nb.make_box(L, per, shift)
    x = wp.array(np.concatenate([one, two]), dtype=wp.vec3, device=DEVICE)
    rep = wp.array(np.repeat(np.arange(2, dtype=np.int32), 500), dtype=wp.int32, device=DEVICE)
    types = wp.full(1000, FLUID_OUTER, dtype=wp.int32, device=DEVICE)
    vl = nb.VerletList(1000, box, rc, 0.0, DEVICE, replica_count=2)
    vl.fit_capacity(x, types, rep)
    got = _list_pairs(vl)
    i, j = got // 1000, got % 1000
    assert np.all((i < 500) == (j < 500))
    for r, pts in enumerate((one, two)):
        ref, border = _reference_pairs(pts, L, per, shift, rc)
        mine = got[(i >= 500 * r) & (i < 500 * (r + 1))]
        mine = (mine // 1000 - 500 * r) * 500 + (mine % 1000 - 500 * r)
        assert np.array_equal(np.setdiff1d(mine, border), ref)


def test_wrap_just_below_zero_keeps_x_and_row_shift_consistent():
    # x = -1e-7 wraps to Lx - 1e-7, which rounds to Lx in float32: the image must then be x = 0 with no
    # row shift (an x of 0 with y shifted by Δλ would teleport the particle by Δλ)
    box = nb.make_box((35.0, 35.0, 10.0), (True, True, False), 2.4)
    x = wp.array(np.array([[-1e-7, 20.0, 5.0], [-0.01, 20.0, 5.0], [35.0, 20.0, 5.0]], np.float32), dtype=wp.vec3,
                 device=DEVICE)
    wp.launch(nb.wrap_positions, 3, inputs=[box, one_replica(3), x], device=DEVICE)
    got = x.numpy()
    for p in got:  # every image is within 1e-5 µm of a lattice translate of its start
        assert 0.0 <= p[0] < 35.0
    assert abs(got[0, 0]) < 1e-5 and abs(got[0, 1] - 20.0) < 1e-5 or abs(got[0, 0] - 35.0) < 1e-5 and abs(got[0, 1] - 22.4) < 1e-5
    np.testing.assert_allclose(got[1], [34.99, 22.4, 5.0], atol=1e-4)
    np.testing.assert_allclose(got[2], [0.0, 17.6, 5.0], atol=1e-5)


def test_cell_sort_matches_numpy_and_is_in_index_order():
    L, per, shift = (5.3, 4.9, 4.4), (True, True, False), 1.3
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 1, (900, 3)).astype(np.float32) * np.array(L, np.float32)
    pts[:20, 2] = -0.3  # wall layers outside a bounded axis fall into the edge cells
    box = nb.make_box(L, per, shift)
    x = wp.array(pts, dtype=wp.vec3, device=DEVICE)
    rep = one_replica(900)
    cells = nb.CellList(900, box, 1.2, 1, DEVICE)
    cells.sort(x, rep, 700)  # only the first 700 particles
    dims = np.array([cells.dims[a] for a in range(3)])
    size = np.array(L) / dims
    ijk = np.clip(np.floor(pts[:700] / size).astype(int), 0, dims - 1)
    linear = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    start, members = cells.cell_start.numpy(), cells.members.numpy()
    assert start[-1] == 700
    expected = np.argsort(linear, kind="stable")  # cell-major, index order inside a cell
    assert np.array_equal(members[:700], expected)
    assert np.array_equal(np.diff(start), np.bincount(linear, minlength=len(start) - 1))


def test_build_is_reproducible_and_overflow_is_reported():
    _, x, types, vl = _setup(1200, (6.0, 6.0, 6.0), (True, True, True), 1.0, 1.0, 0.2)
    first = vl.index.numpy().copy(), vl.count.numpy().copy()
    vl.build(x, types)
    assert np.array_equal(first[0], vl.index.numpy()) and np.array_equal(first[1], vl.count.numpy())
    assert not vl.check_overflow()
    small = nb.VerletList(1200, vl.box, 1.0, 0.2, DEVICE, capacity=8)
    small.build(x, types)  # the in-graph build never grows: the overflow is sticky until asked
    assert small.check_overflow()


def _rows(vl):
    """Per row i: (the front part, the back part in the order found) as lists."""
    idx, cnt, back = vl.index.numpy(), vl.count.numpy(), vl.membrane_entries.numpy()
    last = vl.capacity - 1
    return [(idx[:cnt[i], i].tolist(), [int(idx[last - q, i]) for q in range(back[i])]) for i in range(vl.n)]


def test_rows_hold_fluid_in_front_membrane_vertices_at_the_back_and_no_vertex_pairs():
    """With a membrane tail (particles from ``first`` on), each fluid row's front part holds its
    fluid neighbours and its back part its vertex neighbours, a vertex row only fluid ones, the two
    parts together are the float64 reference's pairs less the vertex–vertex ones, and the rows with a
    back part are listed in order in ``coupled_rows``."""
    n, first, L, per, shift, rc = 900, 780, (5.3, 4.9, 4.4), (True, True, True), 1.3, 1.1
    rng = np.random.default_rng(8)
    pts = rng.uniform(0, 1, (n, 3)).astype(np.float32) * np.array(L, np.float32)
    box = nb.make_box(L, per, shift)
    x = wp.array(pts, dtype=wp.vec3, device=DEVICE)
    types = wp.full(n, FLUID_OUTER, dtype=wp.int32, device=DEVICE)
    vl = nb.VerletList(n, box, rc, 0.0, DEVICE, membrane_first=first)
    vl.fit_capacity(x, types)
    rows = _rows(vl)
    assert all(max(front, default=-1) < first for front, _ in rows)
    assert all(min(back, default=first) >= first for _, back in rows)
    assert all(not back for _, back in rows[first:])
    assert sum(len(back) for _, back in rows[:first]) > 0
    coupled = np.flatnonzero(vl.membrane_entries.numpy() > 0)  # compacted in index order for the coupling
    assert vl.coupled_start.numpy()[-1] == len(coupled)
    assert np.array_equal(vl.coupled_rows.numpy()[:len(coupled)], coupled)
    ref, border = _reference_pairs(pts, L, per, shift, rc)
    both = ref // n >= first
    both &= ref % n >= first
    got = np.setdiff1d(_list_pairs(vl), border)
    assert np.array_equal(got, np.setdiff1d(ref[~both], border))


def test_headroom_grows_the_capacity_with_the_same_rows():
    """``keep_headroom`` reallocates once the longest row passes 90 % of the capacity and rebuilds
    from the last build's positions: every row, both parts, the same entries in the same order."""
    n, first = 900, 780
    rng = np.random.default_rng(9)
    L = (5.3, 4.9, 4.4)
    box = nb.make_box(L, (True, True, True), 1.3)
    x = wp.array(rng.uniform(0, 1, (n, 3)).astype(np.float32) * np.array(L, np.float32), dtype=wp.vec3,
                 device=DEVICE)
    types = wp.full(n, FLUID_OUTER, dtype=wp.int32, device=DEVICE)
    vl = nb.VerletList(n, box, 1.1, 0.2, DEVICE, capacity=8, membrane_first=first)
    vl.fit_capacity(x, types)
    before, cap = _rows(vl), vl.capacity  # grown from 8 at margin 1: the longest row fills it
    assert int(vl.max_count.numpy()[0]) == cap
    assert vl.keep_headroom(types)
    assert vl.capacity == int(np.ceil(cap * 1.3)) + 16
    assert _rows(vl) == before
    assert not vl.keep_headroom(types) and not vl.check_overflow()
