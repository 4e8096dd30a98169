"""The membrane's force terms in one pass: WLC-POW bonds, Juelicher bending, area and volume
constraints, membrane viscosity (``membrane_wlc``, ``membrane_bending``, ``membrane_area_volume``,
``membrane_viscosity`` hold each term's energy and force functions; this file only sums them).

One thread per membrane vertex gathers its own bonds and triangles (no atomics, deterministic); the
moduli are read per cell through ``vertex_cell`` (``membrane_moduli``), the cell's area and volume from
the per-cell pass (``membrane_cells.measure_cells``), and each vertex's bending factors from
``membrane_bending.eval_vertex_curvature``: both must have run at the same positions.
``terms`` is a bit mask of TERM_*.

r-RESPA inner steps (``membrane_kick_drift``): the conservative membrane force at x_in, then
v += h F/m and x_out = x_in + h v; x_in and x_out are different buffers (neighbours read x_in).
Units: µm, τ, k_BT.
"""
from typing import Any

import warp as wp

from .membrane_area_volume import area_volume_vertex_force
from .membrane_bending import bending_vertex_force
from .membrane_moduli import GAMMA_C, GAMMA_T, KA, KD, KS, KV, POW_M, X0
from .membrane_viscosity import viscous_vertex_force
from .membrane_wlc import wlc_vertex_force

TERM_WLC = wp.constant(1)
TERM_BENDING = wp.constant(2)
TERM_AREA_VOLUME = wp.constant(4)
TERM_VISCOSITY = wp.constant(8)
CONSERVATIVE_TERMS = 7


@wp.func
def conservative_vertex_force(
    x: wp.array(dtype=Any),
    x_offset: int,
    v: int,
    terms: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    edge_length0: wp.array(dtype=Any),
    tri_vertices: wp.array2d(dtype=wp.int32),
    tri_area0: wp.array(dtype=Any),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_moduli: wp.array2d(dtype=Any),
    cell_area: wp.array(dtype=Any),
    cell_volume: wp.array(dtype=Any),
    cell_area0: wp.array(dtype=Any),
    cell_volume0: wp.array(dtype=Any),
    vertex_curvature: wp.array2d(dtype=Any),
):
    """Sum of the conservative terms in ``terms`` on membrane vertex v [k_BT/µm]; ``vertex_curvature``
    (the bending's first pass, ``membrane_bending.eval_vertex_curvature``) must be of the same x."""
    c = vertex_cell[v]
    force = x[x_offset + v] * type(cell_area0[c])(0.0)
    if (terms & TERM_WLC) != 0:
        force = force + wlc_vertex_force(x, x_offset, v, edge_vertices, edge_length0, vertex_edge_offsets,
                                         vertex_edges, cell_moduli[c, KS], cell_moduli[c, X0], cell_moduli[c, POW_M])
    if (terms & TERM_BENDING) != 0:
        force = force + bending_vertex_force(x, x_offset, v, edge_vertices, edge_wings, tri_vertices,
                                             vertex_edge_offsets, vertex_edges, vertex_tri_offsets, vertex_tris,
                                             vertex_curvature)
    if (terms & TERM_AREA_VOLUME) != 0:
        force = force + area_volume_vertex_force(x, x_offset, v, tri_vertices, tri_area0, vertex_tri_offsets,
                                                 vertex_tris, cell_area[c], cell_area0[c], cell_volume[c],
                                                 cell_volume0[c], cell_moduli[c, KA], cell_moduli[c, KD],
                                                 cell_moduli[c, KV])
    return force


@wp.kernel
def eval_membrane_forces(
    particle_x: wp.array(dtype=Any),
    particle_v: wp.array(dtype=Any),
    vertex_offset: int,
    terms: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    edge_length0: wp.array(dtype=Any),
    tri_vertices: wp.array2d(dtype=wp.int32),
    tri_area0: wp.array(dtype=Any),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_moduli: wp.array2d(dtype=Any),
    cell_area: wp.array(dtype=Any),
    cell_volume: wp.array(dtype=Any),
    cell_area0: wp.array(dtype=Any),
    cell_volume0: wp.array(dtype=Any),
    vertex_curvature: wp.array2d(dtype=Any),
    conservative_scale: Any,
    noise_scale: Any,
    cell_noise: wp.array2d(dtype=wp.int32),
    step_counter: wp.array(dtype=wp.int32),
    # outputs
    particle_f: wp.array(dtype=Any),
):
    """particle_f[vertex_offset + tid] += conservative_scale × (conservative terms) + membrane
    viscosity (if TERM_VISCOSITY; noise sqrt(2 k_BT/dt) = ``noise_scale``, of step step_counter[0],
    cell c's bond noise keyed by ``cell_noise[c]`` = (seed, bond key offset))."""
    v = wp.tid()
    force = conservative_scale * conservative_vertex_force(
        particle_x, vertex_offset, v, terms, edge_vertices, edge_wings, edge_length0, tri_vertices, tri_area0,
        vertex_edge_offsets, vertex_edges, vertex_tri_offsets, vertex_tris, vertex_cell, cell_moduli, cell_area,
        cell_volume, cell_area0, cell_volume0, vertex_curvature)
    if (terms & TERM_VISCOSITY) != 0:
        c = vertex_cell[v]
        force = force + viscous_vertex_force(particle_x, particle_v, vertex_offset, v, edge_vertices,
                                             vertex_edge_offsets, vertex_edges, cell_moduli[c, GAMMA_T],
                                             cell_moduli[c, GAMMA_C], noise_scale, cell_noise[c, 0],
                                             step_counter[0], cell_noise[c, 1])
    particle_f[vertex_offset + v] = particle_f[vertex_offset + v] + force


@wp.kernel
def membrane_kick_drift(
    x_in: wp.array(dtype=wp.vec3),
    in_offset: int,
    vertex_offset: int,
    particle_mass: wp.array(dtype=float),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    edge_length0: wp.array(dtype=float),
    tri_vertices: wp.array2d(dtype=wp.int32),
    tri_area0: wp.array(dtype=float),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_moduli: wp.array2d(dtype=float),
    cell_area: wp.array(dtype=float),
    cell_volume: wp.array(dtype=float),
    cell_area0: wp.array(dtype=float),
    cell_volume0: wp.array(dtype=float),
    vertex_curvature: wp.array2d(dtype=float),
    h: float,
    # outputs
    particle_v: wp.array(dtype=wp.vec3),
    x_out: wp.array(dtype=wp.vec3),
    out_offset: int,
):
    """One inner r-RESPA step of membrane vertex tid: v += h F(x_in)/m, x_out = x_in + h v (vertex m
    at x_in[in_offset + m], x_out[out_offset + m], particle arrays at vertex_offset + m); cell_area,
    cell_volume and vertex_curvature of x_in."""
    m = wp.tid()
    i = vertex_offset + m
    if replica_active[particle_replica[i]] == 0:  # a frozen replica's cell stays where it is
        return
    force = conservative_vertex_force(x_in, in_offset, m, CONSERVATIVE_TERMS, edge_vertices, edge_wings, edge_length0,
                                      tri_vertices, tri_area0, vertex_edge_offsets, vertex_edges, vertex_tri_offsets,
                                      vertex_tris, vertex_cell, cell_moduli, cell_area, cell_volume, cell_area0,
                                      cell_volume0, vertex_curvature)
    vi = particle_v[i] + (h / particle_mass[i]) * force
    particle_v[i] = vi
    x_out[out_offset + m] = x_in[in_offset + m] + h * vi


@wp.kernel
def membrane_first_drift(
    x_old: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    vertex_offset: int,
    h: float,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    out_offset: int,
):
    """The first inner drift of an r-RESPA step: x_out[out_offset + m] = X_old + h v (the outer
    half kick, which carries the first inner half kick, has updated v)."""
    m = wp.tid()
    i = vertex_offset + m
    if replica_active[particle_replica[i]] == 0:
        return
    x_out[out_offset + m] = x_old[i] + h * particle_v[i]
