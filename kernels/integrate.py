"""Velocity-Verlet integration of positions, velocities and spins (Groot–Warren λ = ½ / DPD-VV).

Per step: ``integrate_first_half`` (v += ½dt a, ω += ½dt N/I, x += dt v, wrap into the box), then
forces at the new positions with the half-step velocities, then ``integrate_second_half``
(v += ½dt a, ω += ½dt N/I). a = (f + f_body)/m with the constant body force of the particle's
replica [k_BT/µm per particle], on FLUID_OUTER and FLUID_INNER particles only (the paper: "a constant
body force applied to each fluid particle"; membrane vertices are moved by the fluid, not driven); a
replica with ``replica_body_force_flip`` = 1 has the force reversed for y ≥ Ly/2 (the
reverse-Poiseuille drive). WALL particles never move (v, ω stay 0), nor do the particles of a replica
whose ``replica_active`` is 0 (a batch's replica frozen once decided, ``warpdld.batch``). MEMBRANE
vertices are not wrapped: each cell stays contiguous for its mesh forces and the bounce-back
(``membrane_bounce.recentre_cells`` moves a whole cell back by a lattice vector instead).
"""
import warp as wp

from .neighbours import Box, replica_box, wrap_position
from .particle_types import MEMBRANE, WALL, is_fluid


@wp.func
def body_force(particle_type: int, replica: int, y: float, box: Box, replica_body_force: wp.array(dtype=wp.vec3),
               replica_body_force_flip: wp.array(dtype=wp.int32)) -> wp.vec3:
    """The drive on one particle [k_BT/µm]: its replica's body force for fluid, zero otherwise."""
    if not is_fluid(particle_type):
        return wp.vec3(0.0)
    fb = replica_body_force[replica]
    if replica_body_force_flip[replica] == 1 and y >= 0.5 * box.lengths[1]:
        fb = -fb
    return fb


@wp.kernel
def integrate_first_half(
    particle_type: wp.array(dtype=wp.int32),
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    replica_body_force: wp.array(dtype=wp.vec3),
    replica_body_force_flip: wp.array(dtype=wp.int32),
    box: Box,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    dt: float,
    # outputs
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    x_start: wp.array(dtype=wp.vec3),
):
    """The first half kick and the drift; ``x_start`` [particle_count] gets every position before the
    drift (the bounce's start points), or is empty (shape 0) where no cell needs them: one store in
    this pass instead of a copy of the whole array before it."""
    i = wp.tid()
    xi = x[i]
    if x_start.shape[0] > 0:
        x_start[i] = xi
    if particle_type[i] == WALL or replica_active[particle_replica[i]] == 0:
        return
    fb = body_force(particle_type[i], particle_replica[i], xi[1], box, replica_body_force, replica_body_force_flip)
    vi = v[i] + (0.5 * dt / particle_mass[i]) * (f[i] + fb)
    omega[i] = omega[i] + (0.5 * dt / particle_inertia[i]) * torque[i]
    v[i] = vi
    if particle_type[i] == MEMBRANE:
        x[i] = xi + dt * vi
    else:
        x[i] = wrap_position(xi + dt * vi, replica_box(box, particle_replica[i]))


@wp.kernel
def integrate_second_half(
    particle_type: wp.array(dtype=wp.int32),
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    replica_body_force: wp.array(dtype=wp.vec3),
    replica_body_force_flip: wp.array(dtype=wp.int32),
    box: Box,
    x: wp.array(dtype=wp.vec3),
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    dt: float,
    # outputs
    v: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if particle_type[i] == WALL or replica_active[particle_replica[i]] == 0:
        return
    fb = body_force(particle_type[i], particle_replica[i], x[i][1], box, replica_body_force, replica_body_force_flip)
    v[i] = v[i] + (0.5 * dt / particle_mass[i]) * (f[i] + fb)
    omega[i] = omega[i] + (0.5 * dt / particle_inertia[i]) * torque[i]
