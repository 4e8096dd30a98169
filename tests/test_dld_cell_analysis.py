"""warpdld.analysis.dld_cell: I_d and mode, θ/Φ/θ_D/a/a0/W_eff per frame, d_close/d_far at post tops."""
import json

import numpy as np
import pytest
import trimesh

from warpdld.analysis.dld_cell import (PAPER_REST_SEMI_AXES_UM, cell_dynamics, displacement_index,
                                       nearest_post, post_distances, summarise)
from warpdld.rbc_mesh import load_rbc_mesh

LAM, SHIFT = 35.0, 2.0           # λ, Δλ [µm]: n = 17.5 rows per geometric period
N_ROWS = LAM / SHIFT
POST, R = (17.5, 17.5), 12.5     # post axis in the unit cell, radius [µm]


def rot_z(deg):
    return trimesh.transformations.rotation_matrix(np.radians(deg), [0, 0, 1])[:3, :3]


def rot_x(deg):
    return trimesh.transformations.rotation_matrix(np.radians(deg), [1, 0, 0])[:3, :3]


@pytest.fixture(scope="module")
def rbc():
    return load_rbc_mesh()


# --- displacement index -----------------------------------------------------------------------------

def uneven_x(rows, per_row=40):
    """x(t) that slows down once per row (as a cell does at a post) [µm]."""
    t = np.linspace(0.0, rows * LAM, int(rows * per_row) + 1)
    return t + 0.12 * LAM * np.sin(2 * np.pi * t / LAM) + 3.0


def sawtooth(x, period, rise, drop_fraction=0.03):
    """Rises by `rise` over (1 − drop_fraction) of each period, falls back over the rest."""
    u = np.mod(x, period) / period
    up = 1.0 - drop_fraction
    return np.where(u < up, rise * u / up, rise * (1.0 - u) / drop_fraction)


def test_displaced_cell_rising_one_row_shift_per_row_is_dp():
    x = uneven_x(2 * N_ROWS)
    y = 20.0 + SHIFT * x / LAM + 2.5 * np.sin(2 * np.pi * x / LAM + 0.4)
    d = displacement_index(x, y, LAM, SHIFT)
    assert d.rows == pytest.approx(2 * N_ROWS)
    assert d.i_d == pytest.approx(1.0, abs=0.01) and d.l_ave_um == pytest.approx(SHIFT, abs=0.02)
    assert d.mode == "DP" and d.enough_rows


def plain_slope(x, y):
    return np.polyfit(x, y, 1)[0] * LAM / SHIFT


def end_to_end(x, y):
    return (y[-1] - y[0]) / (x[-1] - x[0]) * LAM / SHIFT


@pytest.mark.parametrize("rows, naive", [(2 * N_ROWS, plain_slope), (2.75 * N_ROWS, end_to_end)])
def test_zigzag_sawtooth_with_zero_mean_lateral_shift_is_zz(rows, naive):
    x = uneven_x(rows)
    naive_id = []
    for phase in np.linspace(0.0, 1.0, 8, endpoint=False):
        # lab frame: y rises Δλ per row for n rows, then the cell passes under a post, falling back λ
        y = 10.0 + sawtooth(x + phase * N_ROWS * LAM, N_ROWS * LAM, LAM) + np.sin(2 * np.pi * x / LAM)
        d = displacement_index(x, y, LAM, SHIFT)
        assert abs(d.i_d) < 0.01 and d.mode == "ZZ" and d.enough_rows
        naive_id.append(naive(x, y))
    # the case is discriminating: a plain least-squares slope (2n rows) or the end-to-end shift
    # (2.75n rows) would put some of these trajectories at the IM threshold or beyond
    assert max(naive_id) > 0.2


def test_intermediate_cell_switching_lanes_every_2n_rows_is_im():
    x = uneven_x(4 * N_ROWS)
    # stays in its lane (rising Δλ per row) for 2n rows, then drops one lane (λ): I_d = 1 − n/2n
    y = 0.5 * SHIFT * x / LAM + sawtooth(x + 300.0, 2 * N_ROWS * LAM, LAM) + np.sin(2 * np.pi * x / LAM)
    d = displacement_index(x, y, LAM, SHIFT)
    assert d.i_d == pytest.approx(0.5, abs=0.05) and d.mode == "IM" and d.enough_rows


def test_short_trajectory_is_flagged_and_bad_inputs_raise():
    x = np.linspace(0.0, 5 * LAM, 101)
    d = displacement_index(x, SHIFT * x / LAM, LAM, SHIFT)
    assert d.i_d == pytest.approx(1.0, abs=1e-9) and d.mode == "DP" and not d.enough_rows
    with pytest.raises(ValueError, match="row_shift"):
        displacement_index(x, x, LAM, 0.0)
    with pytest.raises(ValueError, match="downstream"):
        displacement_index(x[::-1], x, LAM, SHIFT)


# --- shape and orientation --------------------------------------------------------------------------

def test_rigid_tumbling_turns_theta_but_not_theta_d(rbc):
    flat = rbc.vertices @ rot_x(-90).T        # symmetry axis z → +y: Φ = 0, θ = 90°
    angles = np.arange(0.0, 721.0, 10.0)
    path = np.stack([3.0 * angles / 10.0, 0.02 * angles, np.zeros_like(angles)], axis=1)
    frames = np.stack([flat @ rot_z(a).T + p for a, p in zip(angles, path)])
    dyn = cell_dynamics(frames, rbc.triangles)
    np.testing.assert_allclose(dyn.theta_deg, 90.0 + angles, atol=0.05)
    np.testing.assert_allclose(dyn.phi_deg, 0.0, atol=0.05)
    np.testing.assert_allclose(dyn.theta_d_deg, 0.0, atol=1e-6)
    np.testing.assert_allclose(dyn.a_ratio, 1.0, atol=1e-9)
    np.testing.assert_allclose(dyn.w_eff, 1.0, atol=1e-9)
    np.testing.assert_allclose(dyn.centroid[:, :2], path[:, :2], atol=0.01)
    # the dimple patch: on the +n side, next to the axis, at the dimple's depth (~0.4 µm)
    depth = (flat[dyn.dimple_vertices] - dyn.centroid[0]) @ dyn.n[0]
    assert np.all((depth > 0.3) & (depth < 0.5))


def test_tilted_cell_gives_phi_and_theta(rbc):
    # axis n = (cos 35° cos 120°, cos 35° sin 120°, sin 35°)
    x = rbc.vertices @ rot_x(-55).T @ rot_z(30).T
    dyn = cell_dynamics(x[None], rbc.triangles)
    assert dyn.phi_deg[0] == pytest.approx(35.0, abs=0.05)
    assert dyn.theta_deg[0] == pytest.approx(120.0, abs=0.05)


@pytest.mark.parametrize("semi", [(4.0, 1.5, 3.0), (4.0, 1.5, 4.0)], ids=["ellipsoid", "oblate"])
def test_tank_treading_membrane_on_fixed_shape_turns_theta_d_not_theta(semi):
    # n (axis c) along y; a along x and b along z, or a = b (degenerate in-plane eigenvectors, as in
    # the biconcave rest shape, where only the symmetry axis is well defined)
    sphere = trimesh.creation.icosphere(subdivisions=3)
    angles = np.arange(0.0, 541.0, 10.0)
    # material points slide around z over the same surface: the shape and n stay fixed
    frames = np.stack([(sphere.vertices @ rot_z(a).T) * semi + [50.0, 8.0, 5.0] for a in angles])
    dyn = cell_dynamics(frames, sphere.faces)
    np.testing.assert_allclose(dyn.theta_deg, 90.0, atol=1e-6)
    np.testing.assert_allclose(dyn.phi_deg, 0.0, atol=1e-6)
    np.testing.assert_allclose(dyn.a_ratio, 1.0, atol=1e-9)
    np.testing.assert_allclose(dyn.w_eff, 1.0, atol=1e-9)
    assert np.all(np.diff(dyn.theta_d_deg) > 0)
    # θ_D = atan2(a sin α, c cos α) for a material point at angle α: 0 at the dimple, 90° at the
    # rim, 180° at the opposite dimple, +360° per turn
    np.testing.assert_allclose(dyn.theta_d_deg[::9], [0.0, 90.0, 180.0, 270.0, 360.0, 450.0, 540.0],
                               atol=0.5)


def test_a_ratio_and_w_eff_of_anisotropically_scaled_ellipsoid():
    # an icosphere's second moment is isotropic, so scaled copies have exactly the scaled semi-axes
    sphere = trimesh.creation.icosphere(subdivisions=2)
    rest = np.array([4.0, 3.0, 1.5])
    scales = [(1.0, 1.0, 1.0), (1.25, 0.8, 1.2), (0.7, 1.5, 1.0)]
    frames = np.stack([(sphere.vertices * rest * s) @ rot_z(25).T for s in scales])
    # semi-axes per frame: (4, 3, 1.5); (5, 2.4, 1.8); (2.8, 4.5, 1.5) → sorted a ≥ b ≥ c
    dyn = cell_dynamics(frames, sphere.faces)
    np.testing.assert_allclose(dyn.semi_axes[1:] / dyn.rest_semi_axes,
                               [[5 / 4, 2.4 / 3, 1.8 / 1.5], [4.5 / 4, 2.8 / 3, 1.5 / 1.5]], rtol=1e-9)
    np.testing.assert_allclose(dyn.a_ratio, [1.0, 1.25, 1.125], rtol=1e-9)
    np.testing.assert_allclose(dyn.w_eff, [1.0, 2.4 * 1.8 / 4.5, 2.8 * 1.5 / 4.5], rtol=1e-9)
    paper = cell_dynamics(frames, sphere.faces, rest_semi_axes=PAPER_REST_SEMI_AXES_UM)
    a0, b0, c0 = PAPER_REST_SEMI_AXES_UM
    np.testing.assert_allclose(paper.a_ratio, dyn.semi_axes[:, 0] / a0, rtol=1e-12)
    np.testing.assert_allclose(paper.w_eff, dyn.semi_axes[:, 1] * dyn.semi_axes[:, 2] / (b0 * c0),
                               rtol=1e-12)


# --- distances to the post --------------------------------------------------------------------------

RHO = 2.0
SPHERE = trimesh.creation.icosphere(subdivisions=2).vertices * RHO


def ball_at_post(k, m, angle_deg, gap):
    """Sphere of radius RHO whose surface is `gap` from post (k, m) along `angle_deg`, a vertex on
    the radial line on both sides, so d_close = gap and d_far = gap + 2 RHO exactly."""
    radial = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg)), 0.0])
    turn = trimesh.geometry.align_vectors(SPHERE[0] / RHO, -radial)[:3, :3]
    axis = np.array([POST[0] + k * LAM, POST[1] + k * SHIFT + m * LAM, 4.0])
    return SPHERE @ turn.T + axis + (R + gap + RHO) * radial


@pytest.mark.parametrize("shift", [SHIFT, 10.0])
def test_nearest_post_matches_brute_force_over_the_lattice(shift):
    points = np.random.default_rng(3).uniform([-150.0, -150.0], [150.0, 150.0], size=(2000, 2))
    k, m = np.meshgrid(np.arange(-8, 9), np.arange(-8, 9), indexing="ij")
    k, m = k.ravel(), m.ravel()
    lattice = np.stack([POST[0] + k * LAM, POST[1] + k * shift + m * LAM], axis=1)
    best = np.argmin(np.linalg.norm(points[:, None] - lattice[None], axis=2), axis=1)
    index, centre = nearest_post(points, POST, LAM, shift)
    np.testing.assert_array_equal(index, np.stack([k[best], m[best]], axis=1))
    np.testing.assert_allclose(centre, lattice[best], atol=1e-12)


def test_sphere_distances_at_post_top_including_a_periodic_image():
    cases = [(0, 0, 90.0, 1.0), (3, -1, 110.0, 0.7), (-2, 1, -90.0, 1.0), (1, 2, 135.0, 1.0)]
    frames = np.stack([ball_at_post(*c) for c in cases])
    d = post_distances(frames, POST, R, LAM, SHIFT, window_deg=30.0)
    np.testing.assert_array_equal(d.post_index, [c[:2] for c in cases])
    np.testing.assert_allclose(d.post_centre[1], [POST[0] + 3 * LAM, POST[1] + 3 * SHIFT - LAM])
    np.testing.assert_allclose(d.angle_deg, [c[2] for c in cases], atol=1e-9)
    np.testing.assert_array_equal(d.near_top, [True, True, False, False])
    np.testing.assert_allclose(d.d_close[:2], [1.0, 0.7], atol=1e-9)
    np.testing.assert_allclose(d.d_far[:2], [1.0 + 2 * RHO, 0.7 + 2 * RHO], atol=1e-9)
    assert np.all(np.isnan(d.d_close[2:])) and np.all(np.isnan(d.d_far[2:]))
    np.testing.assert_array_equal(d.passages, [[0, 1], [1, 2]])
    # distances are to the post axis in the x-y plane: a centre given at another height changes nothing
    low = post_distances(frames, POST, R, LAM, SHIFT, window_deg=30.0,
                         centroids_um=frames.mean(axis=1) * [1.0, 1.0, 0.0])
    np.testing.assert_allclose(low.d_far, d.d_far, atol=1e-12)
    np.testing.assert_allclose(low.d_close, d.d_close, atol=1e-12)


def test_passages_over_successive_posts_and_summary():
    # a displaced cell sliding over the tops of the posts of rows 0, 1, 2, a different gap at each;
    # slowly over the first (5° per frame: 13 frames within 60°..120°), faster over the others (10°: 7)
    gaps = [1.0, 1.5, 2.0]
    arcs = [np.linspace(150.0, 30.0, 25), np.linspace(150.0, 30.0, 13), np.linspace(150.0, 30.0, 13)]
    frames = np.stack([ball_at_post(k, 0, a, g) for k, (g, arc) in enumerate(zip(gaps, arcs)) for a in arc])
    d = post_distances(frames, POST, R, LAM, SHIFT, window_deg=30.0)
    np.testing.assert_array_equal(d.passages, [[6, 19], [28, 35], [41, 48]])
    np.testing.assert_allclose(d.passage_d_close, gaps, atol=1e-9)
    np.testing.assert_allclose(d.passage_d_far, np.add(gaps, 2 * RHO), atol=1e-9)
    # the overall mean weighs each passage once, not each frame
    assert (d.d_close_mean, d.d_close_min, d.d_close_max) == pytest.approx((1.5, 1.0, 2.0), abs=1e-9)
    assert (d.d_far_mean, d.d_far_min, d.d_far_max) == pytest.approx((5.5, 5.0, 6.0), abs=1e-9)

    triangles = trimesh.creation.icosphere(subdivisions=2).faces
    dyn = cell_dynamics(frames, triangles)
    c = dyn.centroid
    row = summarise(displacement_index(c[:, 0], c[:, 1], LAM, SHIFT), dyn, d)
    json.dumps(row, allow_nan=False)
    assert row["passages"] == 3 and row["d_far_mean_um"] == pytest.approx(5.5, abs=1e-9)
    assert row["mode"] == "DP" and row["enough_rows"] is False
    assert row["w_eff_min"] == pytest.approx(1.0, abs=1e-9)

    away = post_distances(frames[:2], POST, R, LAM, SHIFT)  # frames at 150°, 145°: never near the top
    row = summarise(displacement_index(c[:2, 0], c[:2, 1], LAM, SHIFT), dyn, away)
    json.dumps(row, allow_nan=False)
    assert row["passages"] == 0 and row["d_far_mean_um"] is None and row["d_close_min_um"] is None
