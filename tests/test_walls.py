"""Frozen-particle walls: layer thickness, reflection, lateral-flux controller, reproducibility, and the
quick poiseuille case."""
import dataclasses

import numpy as np
import pytest
import warp as wp

from warpdld.builder import build
from warpdld.geometry import SolidGeometry
from warpdld.kernels import walls as kw
from warpdld.kernels.particle_types import FLUID_OUTER, WALL
from warpdld.scene import scene_from_dict
from warpdld.simulation import Simulation
from warpdld.walls import Walls

wp.config.log_level = wp.LOG_WARNING


def small_scene(kind="plates", **geometry):
    g = {"kind": kind, **geometry}
    if kind == "plates":
        g.setdefault("box_um", [5.0, 5.0, 5.0])
    return scene_from_dict({"geometry": g, "fluid": {"number_density_per_um3": 3.0, "cutoff_um": 1.5},
                            "flow": {"zero_lateral_flux": kind == "dld"}, "run": {"steps": 1}})


@pytest.fixture(scope="module")
def plates():
    return build(small_scene(), "cpu")


@pytest.fixture(scope="module")
def dld():
    return build(small_scene("dld", spacing_um=10.5, post_diameter_um=7.5, height_um=4.0, row_shift_um=0.72), "cpu")


@pytest.mark.parametrize("which", ["plates", "dld"])
def test_wall_layer_is_one_cutoff_thick(which, request):
    model, state, walls, meta = request.getfixturevalue(which)
    geometry, rc = meta["geometry"], meta["params"].cutoff
    x = state.particle_x.numpy()
    t = model.particle_type.numpy()
    d, _, _ = geometry.signed_distance(x)
    assert geometry.wall_thickness_um >= rc
    assert np.all(d[t == WALL] < 0) and np.all(d[t == WALL] >= -geometry.wall_thickness_um)
    assert np.all(d[t == FLUID_OUTER] >= 0)
    # every fluid particle at the surface sees wall particles to a full cutoff depth below it: probe
    # points on the surfaces have wall particles within a cutoff in the solid, at the fluid's density
    probes = x[(t == FLUID_OUTER) & (d < 0.1)]
    walls_x = x[t == WALL]
    n = meta["params"].number_density
    for p in probes[:20]:
        dd = walls_x - p
        dd[:, 0] -= np.round(dd[:, 0] / geometry.cell_um[0]) * geometry.cell_um[0]
        dd[:, 1] -= np.round(dd[:, 1] / geometry.cell_um[1]) * geometry.cell_um[1]
        within = np.linalg.norm(dd, axis=1) < rc
        # about half the cutoff sphere lies in the solid
        assert 0.25 * n * 4.0 / 3.0 * np.pi * rc**3 < within.sum() < 0.8 * n * 4.0 / 3.0 * np.pi * rc**3
    # the frozen layer has the bulk number density
    volume = geometry.cell_um[0] * geometry.cell_um[1] * geometry.wall_thickness_um * 2
    if which == "plates":
        assert (t == WALL).sum() / volume == pytest.approx(n, rel=0.05)


def test_reflection_leaves_no_particle_inside():
    g = SolidGeometry("dld", (10.5, 10.5, 4.0), 0.72, "circle", 7.5, 1.0)
    rng = np.random.default_rng(5)
    x = rng.uniform([0, 0, -0.3], [10.5, 10.5, 4.3], (4000, 3)).astype(np.float32)
    v = rng.normal(0, 1, (4000, 3)).astype(np.float32)
    d0, n0, _ = g.signed_distance(x)
    inside = d0 < 0
    # keep only points that a step could have carried inside: within 0.3 µm of a surface
    keep = d0 > -0.3
    x, v, d0, n0, inside = x[keep], v[keep], d0[keep], n0[keep], inside[keep]
    xa = wp.array(x, dtype=wp.vec3)
    va = wp.array(v, dtype=wp.vec3)
    counters = wp.zeros(2, dtype=wp.int64)
    types = wp.array(np.full(len(x), FLUID_OUTER, np.int32), dtype=wp.int32)
    wp.launch(kw.reflect_at_surfaces, len(x),
              inputs=[types, wp.zeros(len(x), dtype=wp.int32), wp.ones(1, dtype=wp.int32), g.solids(), g.box()],
              outputs=[xa, va, counters])
    d1, _, _ = g.signed_distance(xa.numpy())
    assert np.all(d1 >= 0)
    assert counters.numpy()[0] == inside.sum() > 100
    assert counters.numpy()[1] == 0
    # a reflected particle that was moving into a flat plate leaves with the normal velocity reversed
    v1 = va.numpy()
    plate = inside & (np.abs(n0[:, 2]) == 1.0) & (np.abs(d0) < 0.2)
    k = np.flatnonzero(plate & (np.einsum("ij,ij->i", v, n0) < 0))[:50]
    assert np.allclose(np.einsum("ij,ij->i", v1[k], n0[k]), -np.einsum("ij,ij->i", v[k], n0[k]), atol=1e-5)
    outside = ~inside
    assert np.array_equal(xa.numpy()[outside], x[outside])


def _lateral_run(plates_build, control: bool, steps: int):
    model, state, _, meta = plates_build
    params = meta["params"]
    start = state.to_numpy()
    v = start["particle_v"].copy()
    fluid = model.particle_type.numpy() == FLUID_OUTER
    v[fluid, 1] += 2.0  # a lateral flux to be removed, 40σ of the thermal noise of the mean
    state.particle_v.assign(v)
    walls = Walls(meta["geometry"], params, 1, meta["body_force"], meta["mean_velocity_estimate"], control,
                  _settings(meta), "cpu")
    sim = Simulation(model, state, params, device="cpu", seed=3, cell_reorder=False, walls=walls)  # keeps `start` valid
    sim.run(steps // 2)
    late = []  # the mean over the second half: one snapshot of 375 particles is ±0.05 of thermal noise
    for _ in range(10):
        sim.run(steps // 20)
        late.append(state.particle_v.numpy()[fluid, 1].mean())
    vy = float(np.mean(late))
    state.assign(start)
    model.replica_body_force.assign(np.array([[meta["body_force"], 0.0, 0.0]], np.float32))
    return vy


def _settings(meta):
    from warpdld.walls import WallSettings

    return WallSettings(patch_um=max(meta["geometry"].cell_um))


def test_zero_lateral_flux_controller(plates):
    params, h = plates[3]["params"], plates[3]["geometry"].cell_um[2]
    tau_p = h * h * params.mass * params.number_density / (np.pi**2 * params.eta)
    steps = int(1.5 * tau_p / params.dt)  # 1.5 decay times of the slowest plate mode
    free = _lateral_run(plates, False, steps)
    held = _lateral_run(plates, True, steps)
    # of the 2.0 added, wall friction alone keeps 0.37 (18 %) over the second half; the controller
    # takes it through zero and overshoots by about 10 % (measured −0.20 at friction Courant number
    # 1.5, where it updates every step); the thermal noise of this mean is ±0.05
    assert free > 0.2
    assert free - abs(held) > 0.1 and abs(held) < 0.3


def test_same_seed_same_run(plates):
    model, state, _, meta = plates
    start = state.to_numpy()
    out = []
    for _ in range(2):
        state.assign(start)
        walls = Walls(meta["geometry"], meta["params"], 1, meta["body_force"], meta["mean_velocity_estimate"],
                      False, dataclasses.replace(_settings(meta), update_interval=20), "cpu")
        sim = Simulation(model, state, meta["params"], device="cpu", seed=9, cell_reorder=False, walls=walls)
        sim.run(120)
        out.append((state.particle_x.numpy().copy(), walls.wall_shear_force.numpy().copy()))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert np.any(out[0][1] != 0)


@pytest.fixture(scope="module")
def quick_poiseuille():
    from warpdld.validate.walls import case_poiseuille

    return {r.quantity: r for r in case_poiseuille("cpu", True)}


def test_quick_poiseuille_walls_hold(quick_poiseuille):
    rows = quick_poiseuille
    assert set(rows) == {"eta_fit_over_input", "slip_over_umax", "near_wall_density_over_bulk",
                         "particles_inside_walls"}
    for name in ("particles_inside_walls", "near_wall_density_over_bulk", "slip_over_umax"):
        assert rows[name].passed, rows[name].as_dict()
    assert rows["particles_inside_walls"].extra["reflections"] > 0


def test_quick_poiseuille_viscosity(quick_poiseuille):
    """The channel flows with the input η once the fresh packing has aged (fluid.VISCOSITY_CALIBRATION)."""
    assert quick_poiseuille["eta_fit_over_input"].passed, quick_poiseuille["eta_fit_over_input"].as_dict()


def test_adaptive_forces_move_against_slip_and_density_error():
    from warpdld.walls import WallSettings

    g = SolidGeometry("plates", (5.0, 5.0, 5.0), wall_thickness_um=1.5)
    params = build(small_scene(), "cpu")[3]["params"]
    st = WallSettings(patch_um=5.0, density_gain=0.1, min_samples=1)
    w = Walls(g, params, 1, 1.0, 1.0, False, st, "cpu")
    b = w.bins
    layers = b.layers
    # bottom plate (surface 0), one patch: u_x = 0.3 + 2 d (slip 0.3) sampled 100 times per layer
    sums = np.zeros((w.wall_bin_sums.shape[0], 5), np.int64)
    for k in range(layers):
        d = (k + 0.5) * b.layer_um
        sums[k] = [round(100 * (0.3 + 2.0 * d) / w.velocity_quantum), 0, 0, round(100 * d / 2**-24), 100]
    w.wall_bin_sums.assign(sums)
    # bottom plate: the first density layer at half the bulk density, the others at the bulk density
    vol = w.layer_volume.numpy()[: b.density_layers]
    counts = np.zeros(w.wall_density_counts.shape[0], np.int64)
    counts[: b.density_layers] = np.round(params.number_density * vol * 10).astype(np.int64)
    counts[0] //= 2
    w.wall_density_counts.assign(counts)
    w.samples.assign(np.array([10], np.int64))
    counter = wp.zeros(1, dtype=wp.int32)  # step 0: every update is due
    rs = kw.SURFACE_COUNT
    wp.launch(kw.update_density_forces, rs * b.density_layers,
              inputs=[b, w.layer_volume, w.samples, params.number_density, w.replica_density_gain,
                      wp.ones(1, dtype=wp.int32), counter, 1],
              outputs=[w.wall_density_counts, w.wall_density_force, w.layer_density])
    wp.launch(kw.update_shear_forces, rs * w.patch_cells, inputs=[b, w.surface_velocity, w.shear_gain,
                                                                   w.velocity_quantum, 2**-24,
                                                                   wp.ones(1, dtype=wp.int32), counter, 1],
              outputs=[w.wall_bin_sums, w.wall_shear_force])
    shear = w.wall_shear_force.numpy()[: b.inner_layers]
    # target c1 d + c2 d² = 2 d: each inner layer is pushed back by gain × slip
    assert np.allclose(shear[:, 0], -w.shear_gain * 0.3, rtol=1e-3) and np.allclose(shear[:, 1:], 0.0)
    dens = w.wall_density_force.numpy()[: b.density_layers]
    assert dens[0] == pytest.approx(-0.5 * w.density_gain, rel=0.02)  # depleted: pulled towards the wall
    assert np.allclose(dens[1:], 0.0, atol=0.02 * w.density_gain)
    assert not w.wall_bin_sums.numpy().any() and not w.wall_density_counts.numpy().any()


def test_walls_carry_the_fluids_mean_pressure_term():
    """match_wall_pressure: after an update window the walls' p/d² is the fluid's mean over the window's
    samples, and every WALL particle carries it into the force pass."""
    model, state, _, meta = build(small_scene(), "cpu")
    settings = dataclasses.replace(_settings(meta), sample_interval=1, update_interval=10, match_wall_pressure=True)
    walls = Walls(meta["geometry"], meta["params"], 1, meta["body_force"], meta["mean_velocity_estimate"],
                  False, settings, "cpu")
    sim = Simulation(model, state, meta["params"], device="cpu", seed=5, cell_reorder=False, walls=walls)
    types = model.particle_type.numpy()
    sim.step()
    while sim.state.step % 10 != 1:  # until the step just done was an update step (counter ≡ 0 mod 10)
        sim.step()
    window = []
    for _ in range(10):  # each step samples its own forces; the tenth updates the walls
        sim.step()
        window.append(sim.pressure_terms.numpy()[types != WALL, 0].astype(np.float64).mean())
    value = float(walls.wall_pressure_term.numpy()[0])
    assert value == pytest.approx(np.mean(window), rel=1e-5) and value != 0.0
    sim.step()
    assert np.all(sim.pressure_terms.numpy()[types == WALL, 0] == np.float32(value))


def test_shear_drive_moves_the_plates_and_holds_the_couette_profile():
    """`flow.drive = "shear"`: no body force, the frozen plate particles carry ∓γ̇h/2 along x, the walls'
    no-slip targets are those velocities, and over steps 400–600 the fluid follows the line between
    them (mean of the top and bottom quarters near ±¾ of the plate speed)."""
    from warpdld.errors import InputError

    scene = scene_from_dict({"geometry": {"kind": "plates", "box_um": [5.0, 5.0, 5.0]},
                             "flow": {"drive": "shear", "shear_rate_per_s": 200.0, "zero_lateral_flux": False},
                             "run": {"steps": 1}})
    model, state, walls, meta = build(scene, "cpu")
    speed = meta["plate_speed"]
    assert meta["body_force"] == 0.0 and speed == pytest.approx(500e-6 / meta["units"].velocity_m_s)
    x, v, t = state.particle_x.numpy(), state.particle_v.numpy(), model.particle_type.numpy()
    top, bottom = (t == WALL) & (x[:, 2] > 2.5), (t == WALL) & (x[:, 2] < 2.5)
    assert np.all(v[top, 0] == np.float32(speed)) and np.all(v[bottom, 0] == np.float32(-speed))
    np.testing.assert_allclose(walls.surface_velocity.numpy()[:2, 0], [-speed, speed], rtol=1e-6)
    sim = Simulation(model, state, meta["params"], device="cpu", seed=1, walls=walls)
    sim.run(400)
    # one snapshot of a quarter's ~280 particles scatters by ±0.15 of the plate speed (thermal noise):
    # average 20 snapshots, 10 steps apart
    quarters = np.zeros(2)
    for _ in range(20):
        sim.run(10)
        x, v, t = state.particle_x.numpy(), state.particle_v.numpy(), model.particle_type.numpy()
        fluid = t == FLUID_OUTER
        quarters += [v[fluid & (x[:, 2] > 3.75), 0].mean() / speed, v[fluid & (x[:, 2] < 1.25), 0].mean() / speed]
    upper, lower = quarters / 20
    assert 0.6 < upper < 0.9 and -0.9 < lower < -0.6
    assert np.all(v[t == WALL, 0][x[t == WALL, 2] > 2.5] == np.float32(speed))  # plates keep their speed
    with pytest.raises(InputError, match="flow.drive"):
        scene_from_dict({"geometry": {"kind": "dld"}, "flow": {"drive": "shear", "shear_rate_per_s": 1.0},
                         "run": {"steps": 1}})
    with pytest.raises(InputError, match="flow.shear_rate_per_s"):
        scene_from_dict({"geometry": {"kind": "plates", "box_um": [5.0, 5.0, 5.0]}, "flow": {"drive": "shear"},
                         "run": {"steps": 1}})
