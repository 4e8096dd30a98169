"""The drive acts on fluid only (the paper, section II.C: "a constant body force applied to each fluid
particle" and "an adaptive force ... in the y direction to ensure no net flux"): outer and inner
fluid get their replica's body force, wall particles and membrane vertices none, for the x force and
for the lateral controller's y force, with one replica and with several; the controller's flux
counts fluid particles only."""
import numpy as np
import pytest
import warp as wp

from warpdld.kernels import integrate as kint
from warpdld.kernels import walls as kw
from warpdld.kernels.particle_types import FLUID_INNER, FLUID_OUTER, MEMBRANE, WALL
from warpdld.model import make_model, make_state

wp.config.log_level = wp.LOG_WARNING
DT, MASS = 0.01, 2.0


def mixed_model(replicas: int, seed: int = 0):
    """Particles of every type spread over ``replicas`` replicas (random types and replicas)."""
    rng = np.random.default_rng(seed)
    n = 400
    types = rng.choice([FLUID_OUTER, FLUID_INNER, WALL, MEMBRANE], n, p=[0.5, 0.15, 0.2, 0.15]).astype(np.int32)
    replica = rng.integers(0, replicas, n).astype(np.int32)
    model = make_model(types, MASS, 1.0, (10.0, 10.0, 10.0), particle_replica=replica, replica_count=replicas)
    state = make_state(rng.uniform(0.0, 10.0, (n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))
    return model, state, types, replica


def drive_per_particle(model, state) -> np.ndarray:
    """The drive on each particle [force per particle], read off the velocity kick of the second half
    step with zero pair forces: Δv = ½ dt F_drive / m."""
    v0 = state.particle_v.numpy().copy()
    wp.launch(kint.integrate_second_half, model.particle_count,
              inputs=[model.particle_type, model.particle_mass, model.particle_inertia, model.particle_replica,
                      model.replica_active, model.replica_body_force, model.replica_body_force_flip, model.box, state.particle_x,
                      state.particle_f, state.particle_torque, DT],
              outputs=[state.particle_v, state.particle_omega])
    return (state.particle_v.numpy() - v0).astype(np.float64) * 2.0 * MASS / DT


def check_fluid_only(model, state, types, replica, forces):
    drive = drive_per_particle(model, state)
    fluid = (types == FLUID_OUTER) | (types == FLUID_INNER)
    assert np.all(drive[~fluid] == 0.0), "a wall particle or membrane vertex is driven"
    for r, f in enumerate(forces):
        mine = fluid & (replica == r)
        assert mine.sum() > 0
        np.testing.assert_allclose(drive[mine], np.broadcast_to(f, (mine.sum(), 3)), rtol=1e-5)
        np.testing.assert_allclose(drive[mine].sum(axis=0), mine.sum() * np.asarray(f), rtol=1e-5)


@pytest.mark.parametrize("replicas", [1, 3])
def test_body_force_acts_on_fluid_only(replicas):
    model, state, types, replica = mixed_model(replicas)
    forces = [(0.5 + r, 0.0, 0.0) for r in range(replicas)]
    for r, f in enumerate(forces):
        model.set_body_force(f, replica=r)
    check_fluid_only(model, state, types, replica, forces)


def run_lateral_controller(model, state, gain: float):
    """One update of the lateral PI controller on the current velocities (due at step 0)."""
    sums = wp.zeros((model.replica_count, 4), dtype=wp.int64)
    counter = wp.zeros(1, dtype=wp.int32)
    integral = wp.zeros(model.replica_count, dtype=float)
    mean = wp.zeros(model.replica_count, dtype=wp.vec3)
    quantum = 2.0**-20
    wp.launch_tiled(kw.accumulate_replica_velocity, dim=[kw.sum_blocks(model.particle_count)],
                    inputs=[state.particle_v, model.particle_type, model.particle_replica, model.replica_active,
                            quantum, counter, 1],
                    outputs=[sums], block_dim=kw.SUM_BLOCK)
    gains = wp.array([(gain, 0.0)] * model.replica_count, dtype=wp.vec2)
    wp.launch(kw.update_lateral_force, model.replica_count, inputs=[quantum, gains, model.replica_active, counter, 1],
              outputs=[sums, integral, mean, model.replica_body_force])
    return mean.numpy()


@pytest.mark.parametrize("replicas", [1, 3])
def test_lateral_controller_counts_and_drives_fluid_only(replicas):
    model, state, types, replica = mixed_model(replicas, seed=1)
    fluid = (types == FLUID_OUTER) | (types == FLUID_INNER)
    v = np.zeros((len(types), 3), np.float32)
    # membrane vertices and (hypothetically moving) wall particles stream along y; the fluid's mean
    # lateral velocity per replica is u_r: the controller must see u_r only
    v[~fluid, 1] = 50.0
    u = np.array([0.1 * (r + 1) for r in range(replicas)])
    v[fluid, 1] = u[replica[fluid]]
    state.particle_v.assign(v)
    for r in range(replicas):
        model.set_body_force((1.0, 0.0, 0.0), replica=r)
    gain = 2.0
    mean = run_lateral_controller(model, state, gain)
    np.testing.assert_allclose(mean[:, 1], u, rtol=1e-5)
    fy = model.replica_body_force.numpy()[:, 1]
    np.testing.assert_allclose(fy, -gain * u, rtol=1e-5)
    state.particle_v.zero_()
    check_fluid_only(model, state, types, replica, [(1.0, fy[r], 0.0) for r in range(replicas)])
