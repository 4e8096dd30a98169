"""Membrane viscosity: dissipative and random bond forces (Fedosov et al., Biophys. J. 98, 2215 (2010)).

For bond ij with e = (x_i - x_j)/|x_i - x_j| and v_ij = v_i - v_j, the force on i (minus it on j):

    F^D = -gamma_T v_ij - gamma_C (v_ij . e) e
    F^R = sqrt(2 k_BT / dt) [ sqrt(2 gamma_T) W^S + sqrt(3 gamma_C - gamma_T) tr(W)/3 1 ] . e

W is a 3x3 matrix of independent standard normal numbers, W^S = (W + W^T)/2 - tr(W)/3 1 its
symmetric traceless part. <F^R F^R^T> dt = 2 k_BT (gamma_T 1 + gamma_C e e^T), which is the
dissipation matrix: fluctuation-dissipation holds for any gamma_T <= 3 gamma_C.

Random numbers are counter based, keyed on (seed, step, bond id); both end vertices regenerate the
same numbers, so F^R_ij = -F^R_ji exactly and the gather needs no atomics (``viscous_vertex_force``,
called by the fused pass of ``membrane_forces``; gamma_T, gamma_C per cell).
"""
from typing import Any

import warp as wp


@wp.func
def bond_viscous_force(x_ij: Any, v_ij: Any, gamma_t: Any, gamma_c: Any, noise_scale: Any,
                       seed: int, step: int, bond: int):
    """Dissipative + random force on i of bond ij [force]; ``noise_scale`` = sqrt(2 k_BT/dt)."""
    e = wp.normalize(x_ij)
    force = -gamma_t * v_ij - gamma_c * wp.dot(v_ij, e) * e
    if noise_scale > type(gamma_t)(0.0):
        state = wp.rand_init(wp.int32(wp.rand_init(seed, step)), bond)
        # rows of W; W e and W^T e give the symmetric part without building the matrix
        r0 = type(x_ij)(type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)))
        r1 = type(x_ij)(type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)))
        r2 = type(x_ij)(type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)), type(gamma_t)(wp.randn(state)))
        w_e = type(x_ij)(wp.dot(r0, e), wp.dot(r1, e), wp.dot(r2, e))
        wt_e = r0 * e[0] + r1 * e[1] + r2 * e[2]
        third_trace = (r0[0] + r1[1] + r2[2]) / type(gamma_t)(3.0)
        sym_e = type(gamma_t)(0.5) * (w_e + wt_e) - third_trace * e
        trace_amp = wp.sqrt(wp.max(type(gamma_t)(3.0) * gamma_c - gamma_t, type(gamma_t)(0.0)))
        force = force + noise_scale * (wp.sqrt(type(gamma_t)(2.0) * gamma_t) * sym_e + trace_amp * third_trace * e)
    return force


@wp.func
def viscous_vertex_force(
    x: wp.array(dtype=Any),
    particle_v: wp.array(dtype=Any),
    vertex_offset: int,
    v: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    gamma_t: Any,
    gamma_c: Any,
    noise_scale: Any,
    seed: int,
    step: int,
    edge_key_offset: int,
):
    """Dissipative and random bond forces on membrane vertex v [force], the noise of step ``step``
    keyed on (seed, step, e − ``edge_key_offset``): a batch gives each replica's cell the keys its
    run alone would use."""
    force = x[vertex_offset + v] * type(gamma_t)(0.0)
    for k in range(vertex_edge_offsets[v], vertex_edge_offsets[v + 1]):
        e = vertex_edges[k]
        i = edge_vertices[e, 0]
        j = edge_vertices[e, 1]
        f_ij = bond_viscous_force(x[vertex_offset + i] - x[vertex_offset + j],
                                  particle_v[vertex_offset + i] - particle_v[vertex_offset + j],
                                  gamma_t, gamma_c, noise_scale, seed, step, e - edge_key_offset)
        if i == v:
            force = force + f_ij
        else:
            force = force - f_ij
    return force
