"""Bending of the RBC membrane: Juelicher's discrete Helfrich energy with spontaneous curvature.

    E_b = 2 kappa sum_i (M_i - H0 A_i)^2 / A_i,   M_i = (1/4) sum_{edges ij} l_ij theta_ij,
    A_i = (1/3) sum of the areas of the triangles at i,   H0 = C0 / 2,

the discretisation of (kappa/2) closed-integral (C1 + C2 - C0)^2 dA = 2 kappa closed-integral (H - H0)^2 dA
(F. Juelicher, J. Phys. II France 6, 1797 (1996); Mirheo ``dihedral/juelicher.h``). theta_ij is the
signed angle between the outward normals of the two triangles at edge ij, positive where the surface
is convex, so a sphere of radius R has H = M_i/A_i = +1/R and E_b = 8 pi kappa (1 - C0 R/2)^2.

Two passes, each thread writing only its own entry: ``eval_vertex_curvature`` stores
(dE/dM_i, dE/dA_i) of every vertex (``vertex_curvature_terms``: M_i, A_i -> dE/dM_i, dE/dA_i, E_i), then
``bending_vertex_force`` (called by the fused pass of ``membrane_forces``) reads them for v and its
ring neighbours u (E_b depends on x_v through M_i and A_i of those only) and gathers

  -dE/dx_v = -sum_{edges vu} [ (dE/dM_v + dE/dM_u)/4 d(l theta)_vu/dx_v
                               + sum_{T = (v, u, w) at edge vu} ( dE/dM_u l_uw/4 d theta_uw/dx_v
                                                                + dE/dA_u/3 dA_T/dx_v ) ]
             - sum_{T at v} dE/dA_v/3 dA_T/dx_v

(each triangle T at v is met from both of its edges at v, once for each of its other corners).
Storing the factors instead of recomputing them for each of v's ~6 neighbours in v's thread (as
before) cuts the pass's dihedrals ~7×; the values are the same bits (the same function computes them).
Dihedral gradient (Bridson et al. 2003 form): for edge i -> j with wings k (triangle i,j,k) and
l (triangle j,i,l), unnormalised normals n1, n2 and e = x_j - x_i:
  d theta/d x_k = -|e| n1/|n1|^2,  d theta/d x_l = -|e| n2/|n2|^2,
  d theta/d x_j = -a_k g_k - a_l g_l,  d theta/d x_i = -(1 - a_k) g_k - (1 - a_l) g_l,
with a_w = (x_w - x_i).e/|e|^2 and g_w = d theta/d x_w.
"""
from typing import Any

import warp as wp

from .membrane_moduli import H0, KAPPA


@wp.func
def dihedral_angle(xi: Any, xj: Any, xk: Any, xl: Any):
    """Signed angle between the normals of (i, j, k) and (j, i, l), > 0 where convex [rad]."""
    n1 = wp.cross(xj - xi, xk - xi)
    n2 = wp.cross(xi - xj, xl - xj)
    e = wp.normalize(xj - xi)
    return wp.atan2(wp.dot(wp.cross(n1, n2), e), wp.dot(n1, n2))


@wp.func
def dihedral_wing_gradients(xi: Any, xj: Any, xk: Any, xl: Any):
    """(d theta/d x_k, d theta/d x_l) of ``dihedral_angle``."""
    n1 = wp.cross(xj - xi, xk - xi)
    n2 = wp.cross(xi - xj, xl - xj)
    el = wp.length(xj - xi)
    return -el / wp.dot(n1, n1) * n1, -el / wp.dot(n2, n2) * n2


@wp.func
def dihedral_end_gradient(xi: Any, xj: Any, xk: Any, xl: Any, at_j: bool):
    """d theta/d x_i (``at_j`` False) or d theta/d x_j (``at_j`` True) of ``dihedral_angle``."""
    gk, gl = dihedral_wing_gradients(xi, xj, xk, xl)
    e = xj - xi
    e2 = wp.dot(e, e)
    ak = wp.dot(xk - xi, e) / e2
    al = wp.dot(xl - xi, e) / e2
    if not at_j:
        one = type(e2)(1.0)
        ak = one - ak
        al = one - al
    return -ak * gk - al * gl


@wp.func
def vertex_curvature_terms(
    x: wp.array(dtype=Any),
    x_offset: int,
    u: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    kappa: Any,
    h0: Any,
):
    """(dE/dM, dE/dA, E) of vertex u from its integrated mean curvature M_u [length] and area A_u
    [length^2]."""
    zero = kappa * type(kappa)(0.0)
    curvature = zero
    for k in range(vertex_edge_offsets[u], vertex_edge_offsets[u + 1]):
        e = vertex_edges[k]
        xi = x[x_offset + edge_vertices[e, 0]]
        xj = x[x_offset + edge_vertices[e, 1]]
        theta = dihedral_angle(xi, xj, x[x_offset + edge_wings[e, 0]], x[x_offset + edge_wings[e, 1]])
        curvature = curvature + wp.length(xi - xj) * theta
    curvature = curvature / type(kappa)(4.0)
    area = zero
    for k in range(vertex_tri_offsets[u], vertex_tri_offsets[u + 1]):
        t = vertex_tris[k]
        xa = x[x_offset + tri_vertices[t, 0]]
        area = area + wp.length(wp.cross(x[x_offset + tri_vertices[t, 1]] - xa, x[x_offset + tri_vertices[t, 2]] - xa))
    area = area / type(kappa)(6.0)
    excess = curvature - h0 * area
    two = type(kappa)(2.0)
    return (two * two * kappa * excess / area, -two * kappa * excess * (curvature + h0 * area) / (area * area),
            two * kappa * excess * excess / area)


@wp.kernel
def eval_vertex_curvature(
    particle_x: wp.array(dtype=Any),
    vertex_offset: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_moduli: wp.array2d(dtype=Any),
    # outputs
    vertex_curvature: wp.array2d(dtype=Any),
    vertex_energy: wp.array(dtype=Any),
):
    """vertex_curvature[v] = (dE/dM_v [energy/length], dE/dA_v [energy/length²]), the first pass of the
    bending force, and vertex_energy[v] = E_v [energy], of membrane vertex v = tid at
    particle_x[vertex_offset + v]."""
    v = wp.tid()
    c = vertex_cell[v]
    dm, da, energy = vertex_curvature_terms(particle_x, vertex_offset, v, edge_vertices, edge_wings, tri_vertices,
                                            vertex_edge_offsets, vertex_edges, vertex_tri_offsets, vertex_tris,
                                            cell_moduli[c, KAPPA], cell_moduli[c, H0])
    vertex_curvature[v, 0] = dm
    vertex_curvature[v, 1] = da
    vertex_energy[v] = energy


@wp.func
def corner_area_gradient(xv: Any, xq: Any, xr: Any):
    """(dA_T/dx_v, unnormalised outward normal) of triangle T = (v, q, r), counter-clockwise."""
    n = wp.cross(xq - xv, xr - xv)
    return type(xv[0])(0.5) * wp.cross(wp.normalize(n), xr - xq), n


@wp.func
def bending_vertex_force(
    x: wp.array(dtype=Any),
    x_offset: int,
    v: int,
    edge_vertices: wp.array2d(dtype=wp.int32),
    edge_wings: wp.array2d(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    vertex_edge_offsets: wp.array(dtype=wp.int32),
    vertex_edges: wp.array(dtype=wp.int32),
    vertex_tri_offsets: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_curvature: wp.array2d(dtype=Any),
):
    """-dE_b/dx_v [energy/length] on membrane vertex v (module docstring); ``vertex_curvature``:
    ``eval_vertex_curvature``'s output at the same positions."""
    xv = x[x_offset + v]
    quarter = type(xv[0])(0.25)
    third = type(xv[0])(1.0) / type(xv[0])(3.0)
    dm_v = vertex_curvature[v, 0]
    da_v = vertex_curvature[v, 1]
    grad = xv * type(xv[0])(0.0)
    for k in range(vertex_edge_offsets[v], vertex_edge_offsets[v + 1]):
        e = vertex_edges[k]
        i = edge_vertices[e, 0]
        j = edge_vertices[e, 1]
        wk = edge_wings[e, 0]
        wl = edge_wings[e, 1]
        xi = x[x_offset + i]
        xj = x[x_offset + j]
        xk = x[x_offset + wk]
        xl = x[x_offset + wl]
        at_j = j == v
        u = j
        direction = -wp.normalize(xj - xi)
        if at_j:
            u = i
            direction = -direction
        xu = x[x_offset + u]
        dm_u = vertex_curvature[u, 0]
        da_u = vertex_curvature[u, 1]
        # d(l theta)/dx_v of edge vu: theta dl/dx_v + l dtheta/dx_v
        grad = grad + quarter * (dm_v + dm_u) * (dihedral_angle(xi, xj, xk, xl) * direction
                                                 + wp.length(xj - xi) * dihedral_end_gradient(xi, xj, xk, xl, at_j))
        # the two triangles of the edge, (i, j, k) and (j, i, l), each as (v, q, r) counter-clockwise;
        # v is a wing of their edge (u, w): dtheta_uw/dx_v = -l_uw n/|n|^2
        for side in range(2):
            xw = xk
            xq = xj
            xr = xk
            if side == 0:
                if at_j:
                    xq = xk
                    xr = xi
            else:
                xw = xl
                xq = xl
                xr = xj
                if at_j:
                    xq = xi
                    xr = xl
            area_grad, n = corner_area_gradient(xv, xq, xr)
            l_uw = wp.length(xu - xw)
            grad = grad - quarter * dm_u * l_uw * l_uw / wp.dot(n, n) * n + third * da_u * area_grad
    for k in range(vertex_tri_offsets[v], vertex_tri_offsets[v + 1]):
        t = vertex_tris[k]
        q = tri_vertices[t, 1]
        r = tri_vertices[t, 2]
        if q == v:
            q = tri_vertices[t, 2]
            r = tri_vertices[t, 0]
        elif r == v:
            q = tri_vertices[t, 0]
            r = tri_vertices[t, 1]
        area_grad, _n = corner_area_gradient(xv, x[x_offset + q], x[x_offset + r])
        grad = grad + third * da_v * area_grad
    return -grad

