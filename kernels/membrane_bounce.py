"""Bounce-back of fluid particles at the moving membrane triangles, and inside/outside labelling.

Within one step of length dt every point moves linearly in time s = t/dt ∈ [0, 1]: a fluid particle
from x_old to x_new (its drift), a membrane vertex from X_old to X_new. With p, a, b, c interpolated,

    f(s) = ((b - a) × (c - a)) · (p - a)        (a cubic in s; outward normals: f > 0 outside)

vanishes when the particle lies in the plane of triangle (a, b, c). A crossing is the earliest root of
f in (0, 1] at which the particle lies inside the triangle (barycentric weights ≥ -BARY_TOLERANCE),
over all candidate triangles; the side σ = ±1 it came from is the sign of f just before the root (a
particle may pass behind the plane of a triangle beside its edge and come back in front of it). While a
particle that started within SIDE_BAND of the plane is still on that first stretch, its type decides σ
(FLUID_INNER inside, FLUID_OUTER outside), so that float32 rounding between steps cannot flip it: one
found a hair past the plane and heading away is bounced at s = 0, one heading back is left alone.
Root finding: the turning points of the cubic split [0, 1] into monotone pieces, and the first piece
that brackets a sign change is bisected to float32 resolution. Bisection rather than Newton steps: the
bracket end kept has σ f > 0, so the contact point is on the particle's side, and degenerate
(near-zero leading) coefficients need no special case. Every vector is interpolated as
(1 - s) u_0 + s u_1 in coordinates relative to vertex a, exact at both ends, so the triangle at s = 1
is bitwise the triangle at s = 0 of the next step; the particle is re-derived from its wrapped
position, which may move it by the float32 rounding of its unwrapped coordinates (< 1e-5 µm up to
|x| ~ 100 µm). SIDE_BAND and MEMBRANE_MARGIN therefore grow by ROUNDING (8 ulps) times the largest
coordinate, so that they stay above that rounding for cells far from the origin.

Bounce-back (Fedosov et al., Biophys. J. 98, 2215 (2010); Mirheo): the particle returns to the contact
point at s_c, its velocity becomes v' = 2 u_w - v with u_w the triangle velocity there (barycentric
interpolation of (X_new - X_old)/dt), and it moves on for (1 - s_c) dt with v'. It ends at least
MEMBRANE_MARGIN from the contact triangle on its side. If that second leg crosses a triangle again
(rare), the particle instead rides with the contact point to the end of the step and is put
MEMBRANE_MARGIN off the triangle on its side (a fallback, counted). The momentum m (v' - v) is given
back to the three vertices by the barycentric weights, summed in 64-bit fixed point with integer
atomics, so a step is exact and independent of the order of the threads.

Candidates come from the Verlet list, not from a search over all particles: a particle can only cross
a triangle whose vertices all lie within R = l + 3 D + |Δx| + QUERY_MARGIN of its start, with l the
cell's longest edge at the step's end and D its largest vertex displacement in the step (a point of
the triangle at step time s is within l + 2 D of each of its vertices then, and a vertex moved at most
D since the start) and |Δx| the particle's path (both legs for the second-leg test). The list holds
every pair that was within cutoff + skin at its build, and Simulation keeps it until some particle has
moved skin/2 since, so at the start of a step every pair within R <= cutoff is listed, both ways: the
particle and the vertex each moved < skin/2. The first leg is searched from the triangles' side
(``find_first_crossings``): each triangle is owned by its first vertex, and one thread per entry of
a vertex's list (a fluid particle within R) tests the triangles that vertex owns, so that the work of
a step is spread over ~10⁵ short threads rather than a few thousand long ones (the particle-side scan
was half of the cell's step on an H200 in session 23). The earliest crossing of each particle is kept
by an atomic minimum of a 64-bit key (the float32 bits of s, then the triangle), exact and independent
of the thread order. The second leg of those few particles is searched the same way
(``find_second_crossings``: the threads whose list entry has a first crossing rebuild its bounce with
:func:`first_leg` and test the leg against the triangles their vertex owns, with the reach of both
legs; in session 24 the particle-side scan of that leg, one thread walking its whole list, was most of
the bounce kernel's 0.068 ms on an H100); the bounce kernel then reads and clears both results. Either
way a pair is passed to the exact test only if the bounding box of the triangle's six corners (start
and end of the step) meets that of the particle's path (``boxes_apart``). With the
paper's mesh l ≈ 0.3–0.6 µm against a 1 µm cutoff, and D, |Δx| of order 1e-3 µm per step; a step with
R > cutoff for some particle near a cell is counted (``counters[2]``), since crossings could then be
missed. Only particles within a cell's reach (its largest vertex distance from its centre, plus the
path) are bounced and counted. The per-cell numbers come from one pass
(``kernels/membrane_cells.py``: centre, reach, displacement, longest edge, area, volume, image).

Periodic box: membrane vertices are unwrapped (a cell stays contiguous), fluid positions wrapped.
The exact test of triangle t runs in its cell's frame: the particle is taken at the image
x − T(k) nearest to the triangle's first vertex (T(k) = k_x (Lx, s, 0) + k_y (0, Ly, 0) + k_z (0, 0, Lz),
as in :mod:`neighbours`). Box lengths must exceed a cell's extent plus the step's reach on every
periodic axis. Cells and particles of different replicas never meet (the list never pairs them).

Units: µm, τ, k_BT (mass k_BT τ²/µm², momentum k_BT τ/µm). Membrane vertex m (membrane-local id, all
cells concatenated, cells contiguous) is particle ``vertex_offset + m`` of the particle arrays.
"""
import numpy as np
import warp as wp

from .neighbours import Box, box_displacement, image_range, replica_box, wrap_position
from .membrane_cells import CELL_BLOCK, measure_cells
from .particle_types import FLUID_INNER, FLUID_OUTER, is_fluid
from .walls import fixed_point

SIDE_BAND = wp.constant(1.0e-4)  # µm: within it the particle type, not the sign of f, says the side
MEMBRANE_MARGIN = wp.constant(1.0e-5)  # µm: least distance of a bounced particle from its triangle
ROUNDING = wp.constant(8.0 * 2.0**-23)  # both grow by 8 float32 ulps of the coordinates
BARY_TOLERANCE = wp.constant(1.0e-5)  # barycentric slack: a path through an edge meets both triangles
QUERY_MARGIN = wp.constant(1.0e-2)  # µm added to the candidate radius (covers rounding of the shifts)
BOX_MARGIN = wp.constant(1.0e-3)  # µm added to the band in the bounding-box test: ≫ BARY_TOLERANCE × edge
BISECTION_STEPS = 24  # halvings of a monotone piece: float32 resolution of s
#: Fixed-point quantum of the vertex impulse sums [k_BT τ/µm].
IMPULSE_QUANTUM = 2.0**-32


@wp.func
def nearest_image(d: wp.vec3, box: Box) -> wp.vec3i:
    """k with d - T(k) = box_displacement(d): the image shift of a minimum-image difference."""
    kx = int(0)
    r1 = d[1]
    if box.periodic[0] == 1:
        kx = int(wp.round(d[0] / box.lengths[0]))
        r1 = r1 - float(kx) * box.shift
    ky = int(0)
    if box.periodic[1] == 1:
        ky = int(wp.round(r1 / box.lengths[1]))
    kz = int(0)
    if box.periodic[2] == 1:
        kz = int(wp.round(d[2] / box.lengths[2]))
    return wp.vec3i(kx, ky, kz)


@wp.func
def lattice_vector(k: wp.vec3i, box: Box) -> wp.vec3:
    """T(k) [µm]: the translation of lattice image k (the DLD row shift rides on the x image)."""
    return wp.vec3(float(k[0]) * box.lengths[0], float(k[0]) * box.shift + float(k[1]) * box.lengths[1],
                   float(k[2]) * box.lengths[2])


@wp.func
def rounding_length(p: wp.vec3) -> float:
    """[µm] 8 float32 ulps of the largest coordinate of p: how far rounding may move a point there."""
    return ROUNDING * wp.max(wp.abs(p[0]), wp.max(wp.abs(p[1]), wp.abs(p[2])))


@wp.func
def moving_volume(e1_0: wp.vec3, e1_1: wp.vec3, e2_0: wp.vec3, e2_1: wp.vec3, q_0: wp.vec3, q_1: wp.vec3,
                  s: float) -> float:
    """f(s) [µm³] from the edges e1 = b - a, e2 = c - a and q = p - a at s = 0 and 1 (exact there)."""
    r = 1.0 - s
    return wp.dot(wp.cross(r * e1_0 + s * e1_1, r * e2_0 + s * e2_1), r * q_0 + s * q_1)


@wp.func
def turning_points(k1: float, k2: float, k3: float) -> wp.vec2:
    """Roots in (0, 1) of k1 + 2 k2 s + 3 k3 s² (the derivative of the cubic), ascending; 1 = none."""
    scale = wp.max(wp.abs(k1), wp.max(wp.abs(k2), wp.abs(k3)))
    r0 = float(1.0)
    r1 = float(1.0)
    if scale > 0.0:
        a = 3.0 * k3 / scale
        b = 2.0 * k2 / scale
        c = k1 / scale
        if a == 0.0:
            if b != 0.0:
                r0 = -c / b
        else:
            disc = b * b - 4.0 * a * c
            if disc >= 0.0:
                q = -0.5 * (b + wp.sign(b) * wp.sqrt(disc))  # no cancellation; a ≈ 0 gives r0 far out
                if q != 0.0:
                    r0 = q / a
                    r1 = c / q
    if r0 <= 0.0 or r0 >= 1.0:
        r0 = 1.0
    if r1 <= 0.0 or r1 >= 1.0:
        r1 = 1.0
    return wp.vec2(wp.min(r0, r1), wp.max(r0, r1))


@wp.func
def barycentric(e1: wp.vec3, e2: wp.vec3, q: wp.vec3) -> wp.vec3:
    """Weights of a, b, c of the projection of a + q onto the triangle plane (-1s if degenerate)."""
    d00 = wp.dot(e1, e1)
    d01 = wp.dot(e1, e2)
    d11 = wp.dot(e2, e2)
    d20 = wp.dot(q, e1)
    d21 = wp.dot(q, e2)
    den = d00 * d11 - d01 * d01
    if den <= 0.0:
        return wp.vec3(-1.0, -1.0, -1.0)
    wb = (d11 * d20 - d01 * d21) / den
    wc = (d00 * d21 - d01 * d20) / den
    return wp.vec3(1.0 - wb - wc, wb, wc)


@wp.func
def triangle_crossing(a0: wp.vec3, b0: wp.vec3, c0: wp.vec3, a1: wp.vec3, b1: wp.vec3, c1: wp.vec3,
                      p0: wp.vec3, p1: wp.vec3, side_hint: float, band: float):
    """(s, weights, σ): earliest crossing s ∈ [0, 1] of the path p0 → p1 through the moving triangle
    (a0, b0, c0) → (a1, b1, c1), or s = -1; weights of a, b, c at contact; σ = ±1 the side the particle
    came from (side_hint while it is within ``band`` [µm] of the plane it started next to)."""
    e1_0 = b0 - a0
    e2_0 = c0 - a0
    q_0 = p0 - a0
    e1_1 = b1 - a1
    e2_1 = c1 - a1
    q_1 = p1 - a1
    n0 = wp.cross(e1_0, e2_0)
    f_lo = wp.dot(n0, q_0)
    in_band = wp.abs(f_lo) < band * wp.length(n0)
    de1 = e1_1 - e1_0
    de2 = e2_1 - e2_0
    dq = q_1 - q_0
    n1 = wp.cross(e1_0, de2) + wp.cross(de1, e2_0)
    n2 = wp.cross(de1, de2)
    turns = turning_points(wp.dot(n0, dq) + wp.dot(n1, q_0), wp.dot(n1, dq) + wp.dot(n2, q_0), wp.dot(n2, dq))
    ends = wp.vec3(turns[0], turns[1], 1.0)
    s_found = float(-1.0)
    w_found = wp.vec3(0.0)
    sigma_found = side_hint
    s_lo = float(0.0)
    for piece in range(3):
        s_hi = ends[piece]
        if s_found < 0.0 and s_hi > s_lo:
            f_hi = moving_volume(e1_0, e1_1, e2_0, e2_1, q_0, q_1, s_hi)
            near_start = piece == 0 and in_band
            sigma = wp.sign(f_lo)  # f is monotone on the piece: its side before any root in it
            if near_start:
                sigma = side_hint
            g_lo = sigma * f_lo
            g_hi = sigma * f_hi
            s_c = float(-1.0)
            if g_lo > 0.0 and g_hi <= 0.0:
                lo = s_lo
                hi = s_hi
                for _ in range(BISECTION_STEPS):
                    mid = 0.5 * (lo + hi)
                    if sigma * moving_volume(e1_0, e1_1, e2_0, e2_1, q_0, q_1, mid) > 0.0:
                        lo = mid
                    else:
                        hi = mid
                s_c = lo
            elif near_start and g_lo <= 0.0 and g_hi < g_lo:  # a hair past the plane, heading away
                s_c = 0.0
            if s_c >= 0.0:
                r = 1.0 - s_c
                w = barycentric(r * e1_0 + s_c * e1_1, r * e2_0 + s_c * e2_1, r * q_0 + s_c * q_1)
                if wp.min(w) >= -BARY_TOLERANCE:
                    s_found = s_c
                    w_found = w
                    sigma_found = sigma
            s_lo = s_hi
            f_lo = f_hi
    return s_found, w_found, sigma_found


@wp.func
def boxes_apart(a0: wp.vec3, b0: wp.vec3, c0: wp.vec3, a1: wp.vec3, b1: wp.vec3, c1: wp.vec3, p0: wp.vec3,
                p1: wp.vec3, margin: float) -> bool:
    """Whether the axis-aligned box of the path p0 → p1 and that of the moving triangle's six corners
    (a0, b0, c0 → a1, b1, c1), grown by ``margin`` [µm], are apart. The triangle at every step time lies
    in the convex hull of its corners and the particle on its path, so boxes apart mean no crossing:
    :func:`triangle_crossing` need not run (most candidates fail here; the result is unchanged)."""
    lo = wp.min(wp.min(wp.min(a0, b0), wp.min(c0, a1)), wp.min(b1, c1))
    hi = wp.max(wp.max(wp.max(a0, b0), wp.max(c0, a1)), wp.max(b1, c1))
    path_lo = wp.min(p0, p1)
    path_hi = wp.max(p0, p1)
    apart = bool(False)
    for k in range(3):
        if path_lo[k] > hi[k] + margin or path_hi[k] < lo[k] - margin:
            apart = True
    return apart


@wp.func
def near_vertex(xo: wp.vec3, m: int, vertex_offset: int, x_old: wp.array(dtype=wp.vec3),
                vertex_cell: wp.array(dtype=wp.int32), cell_extent: wp.array(dtype=wp.vec3), reach: float,
                box: Box) -> bool:
    """Whether membrane vertex m started within R = l + 3 D + ``reach`` [µm] of the particle start xo,
    l and D its cell's longest edge and largest displacement (module docstring)."""
    e = cell_extent[vertex_cell[m]]
    r = e[2] + 3.0 * e[1] + reach
    return wp.length_sq(box_displacement(xo - x_old[vertex_offset + m], box)) < r * r


@wp.func
def crossing_of_triangle(
    t: int,
    start: wp.vec3,
    path: wp.vec3,
    s_start: float,
    side_hint: float,
    tri_vertices: wp.array2d(dtype=wp.int32),
    vertex_offset: int,
    x_old: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    box: Box,
):
    """(s, weights, σ, k) of the path start → start + path [µm], over step times s_start → 1, through
    moving triangle t (s = -1 if none; s on that leg's own 0–1 scale). The exact test runs with the
    particle at start - T(k), the image nearest to the triangle's first vertex."""
    ia = tri_vertices[t, 0]
    ib = tri_vertices[t, 1]
    ic = tri_vertices[t, 2]
    xa = x_old[vertex_offset + ia]
    xb = x_old[vertex_offset + ib]
    xc = x_old[vertex_offset + ic]
    ya = x[vertex_offset + ia]
    yb = x[vertex_offset + ib]
    yc = x[vertex_offset + ic]
    k = nearest_image(start - xa, box)
    p0 = start + lattice_vector(-k, box)
    a0 = xa + s_start * (ya - xa)
    b0 = xb + s_start * (yb - xb)
    c0 = xc + s_start * (yc - xc)
    band = SIDE_BAND + rounding_length(p0)
    # a contact lies within the band of the triangle (within BARY_TOLERANCE of its edges)
    if boxes_apart(a0, b0, c0, ya, yb, yc, p0, p0 + path, band + BOX_MARGIN):
        return float(-1.0), wp.vec3(0.0), side_hint, k
    s, w, sigma = triangle_crossing(a0, b0, c0, ya, yb, yc, p0, p0 + path, side_hint, band)
    return s, w, sigma, k


@wp.func
def contact_weights(t: int, p0: wp.vec3, path: wp.vec3, s: float, tri_vertices: wp.array2d(dtype=wp.int32),
                    vertex_offset: int, x_old: wp.array(dtype=wp.vec3), x: wp.array(dtype=wp.vec3)) -> wp.vec3:
    """Barycentric weights of the particle p0 + s path [µm] on moving triangle t at step time s."""
    ia = vertex_offset + tri_vertices[t, 0]
    ib = vertex_offset + tri_vertices[t, 1]
    ic = vertex_offset + tri_vertices[t, 2]
    r = 1.0 - s
    a = r * x_old[ia] + s * x[ia]
    return barycentric(r * x_old[ib] + s * x[ib] - a, r * x_old[ic] + s * x[ic] - a, p0 + s * path - a)


@wp.func
def first_leg(
    key: wp.int64,
    xo: wp.vec3,
    path: wp.vec3,
    side: float,
    vi: wp.vec3,
    dt: float,
    tri_vertices: wp.array2d(dtype=wp.int32),
    vertex_offset: int,
    x_old: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    box: Box,
):
    """The bounce of a particle at its earliest crossing ``key`` (of :func:`find_first_crossings`):
    (triangle, step time s_c, weights w at contact (clamped, summing to 1), σ, image k, contact point
    [µm] in the cell's frame, bounced velocity v' = 2 u_w - v [µm/τ], end of the second leg p [µm],
    normal at s = 1 towards the particle). The second-leg search and the bounce both call it, on the
    same numbers."""
    best_t = int(key % wp.int64(4294967296))
    best_s, best_w, best_sigma, best_k = crossing_of_triangle(best_t, xo, path, 0.0, side, tri_vertices, vertex_offset,
                                                              x_old, x, box)
    if best_s < 0.0:  # the same function on the same numbers as the search; kept should a compiler differ
        best_s = wp.cast(wp.int32(key / wp.int64(4294967296)), float)
        best_w = contact_weights(best_t, xo + lattice_vector(-best_k, box), path, best_s, tri_vertices, vertex_offset,
                                 x_old, x)
    ia = vertex_offset + tri_vertices[best_t, 0]
    ib = vertex_offset + tri_vertices[best_t, 1]
    ic = vertex_offset + tri_vertices[best_t, 2]
    w = wp.max(best_w, wp.vec3(0.0))
    w = w / (w[0] + w[1] + w[2])
    contact = xo + lattice_vector(-best_k, box) + best_s * path
    wall_velocity = (w[0] * (x[ia] - x_old[ia]) + w[1] * (x[ib] - x_old[ib]) + w[2] * (x[ic] - x_old[ic])) / dt
    v_new = 2.0 * wall_velocity - vi
    p = contact + ((1.0 - best_s) * dt) * v_new
    normal = best_sigma * wp.normalize(wp.cross(x[ib] - x[ia], x[ic] - x[ia]))
    return best_t, best_s, w, best_sigma, best_k, contact, v_new, p, normal


#: Crossing key of a particle with no crossing found (larger than every key).
NO_CROSSING = wp.constant(wp.int64(0x7FFFFFFFFFFFFFFF))


@wp.func
def crossing_key(s: float, t: int) -> wp.int64:
    """Order key of a first-leg crossing at step time s ∈ [0, 1] through triangle t: earliest s, then
    lowest t. The bits of a non-negative float32 order as its value, so the key is exact."""
    return wp.int64(wp.cast(s, wp.int32)) * wp.int64(4294967296) + wp.int64(t)


@wp.func
def side_of(kind: int) -> float:
    """σ of a fluid particle's type: -1 for FLUID_INNER (inside its cell), +1 outside."""
    if kind == FLUID_INNER:
        return -1.0
    return 1.0


@wp.func
def listed_particle(q: int, m: int, owned_tri_offsets: wp.array(dtype=wp.int32), list_index: wp.array2d(dtype=wp.int32),
                    list_count: wp.array(dtype=wp.int32), vertex_offset: int) -> int:
    """The q-th list entry of membrane vertex m, or -1 if m owns no triangle or its list is shorter:
    the candidate of thread (q, m) of the triangle-side searches."""
    if owned_tri_offsets[m] == owned_tri_offsets[m + 1]:
        return -1
    iv = vertex_offset + m
    if q >= wp.min(list_count[iv], list_index.shape[0]):
        return -1
    return list_index[q, iv]


@wp.kernel
def find_first_crossings(
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    x_old: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    list_index: wp.array2d(dtype=wp.int32),
    list_count: wp.array(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    owned_tri_offsets: wp.array(dtype=wp.int32),
    owned_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_extent: wp.array(dtype=wp.vec3),
    vertex_offset: int,
    box: Box,
    # outputs
    first_crossing: wp.array(dtype=wp.int64),
):
    """Thread (q, m): the q-th list entry j of membrane vertex m, tested against the triangles whose
    first vertex is m (each triangle has one such owner, so every (particle, triangle) pair is tested
    at most once, by one thread; consecutive threads read consecutive list columns). A fluid particle
    that crosses one of them lowers ``first_crossing[j]`` to the key of that crossing (atomic minimum:
    the earliest crossing, then the lowest triangle, whatever the thread order)."""
    q, m = wp.tid()
    j = listed_particle(q, m, owned_tri_offsets, list_index, list_count, vertex_offset)
    if j < 0:
        return
    kind = particle_type[j]
    if not is_fluid(kind):
        return
    replica = particle_replica[j]
    if replica < replica_active.shape[0]:
        if replica_active[replica] == 0:
            return
    box = replica_box(box, replica)
    xo = x_old[j]
    path = box_displacement(x[j] - xo, box)
    if not near_vertex(xo, m, vertex_offset, x_old, vertex_cell, cell_extent, wp.length(path) + QUERY_MARGIN, box):
        return
    for a in range(owned_tri_offsets[m], owned_tri_offsets[m + 1]):
        t = owned_tris[a]
        s, _w, _sigma, _k = crossing_of_triangle(t, xo, path, 0.0, side_of(kind), tri_vertices, vertex_offset, x_old,
                                                 x, box)
        if s >= 0.0:
            wp.atomic_min(first_crossing, j, crossing_key(s, t))


@wp.kernel
def find_second_crossings(
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    x_old: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    list_index: wp.array2d(dtype=wp.int32),
    list_count: wp.array(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    owned_tri_offsets: wp.array(dtype=wp.int32),
    owned_tris: wp.array(dtype=wp.int32),
    vertex_cell: wp.array(dtype=wp.int32),
    cell_extent: wp.array(dtype=wp.vec3),
    vertex_offset: int,
    box: Box,
    dt: float,
    first_crossing: wp.array(dtype=wp.int64),
    # outputs
    second_crossing: wp.array(dtype=wp.int32),
):
    """Thread (q, m), as :func:`find_first_crossings`, for the few particles j that crossed a triangle
    (``first_crossing[j]`` set): whether the second leg of j's bounce, contact → p over step times
    s_c → 1, crosses a triangle owned by m; if so ``second_crossing[j]`` = 1 (the bounce then falls
    back to the contact point). The candidate rule is the first leg's, with the reach of both legs."""
    q, m = wp.tid()
    j = listed_particle(q, m, owned_tri_offsets, list_index, list_count, vertex_offset)
    if j < 0:
        return
    key = first_crossing[j]
    if key == NO_CROSSING:
        return
    box = replica_box(box, particle_replica[j])
    xo = x_old[j]
    path = box_displacement(x[j] - xo, box)
    _t, best_s, _w, best_sigma, _k, contact, _v, p, _n = first_leg(key, xo, path, side_of(particle_type[j]), v[j], dt,
                                                                   tri_vertices, vertex_offset, x_old, x, box)
    second = wp.length(path) + QUERY_MARGIN + wp.length(p - contact)
    if not near_vertex(xo, m, vertex_offset, x_old, vertex_cell, cell_extent, second, box):
        return
    for a in range(owned_tri_offsets[m], owned_tri_offsets[m + 1]):
        s, _w2, _sigma2, _k2 = crossing_of_triangle(owned_tris[a], contact, p - contact, best_s, best_sigma,
                                                    tri_vertices, vertex_offset, x_old, x, box)
        if s >= 0.0:
            second_crossing[j] = 1


@wp.kernel
def bounce_off_membranes(
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    particle_mass: wp.array(dtype=float),
    x_old: wp.array(dtype=wp.vec3),
    list_cutoff: float,
    tri_vertices: wp.array2d(dtype=wp.int32),
    replica_cells: wp.array(dtype=wp.int32),
    vertex_offset: int,
    cell_centre: wp.array(dtype=wp.vec3),
    cell_extent: wp.array(dtype=wp.vec3),
    box: Box,
    dt: float,
    impulse_quantum: float,
    # outputs
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    vertex_impulse_fixed: wp.array2d(dtype=wp.int64),
    counters: wp.array(dtype=wp.int64),
    first_crossing: wp.array(dtype=wp.int64),
    second_crossing: wp.array(dtype=wp.int32),
):
    """One thread per particle: a fluid particle whose drift x_old → x [µm] crosses a moving triangle
    (vertices x_old → x at ``vertex_offset + m``; the earliest crossing found by
    :func:`find_first_crossings`, whether its second leg crosses again by
    :func:`find_second_crossings`, both read and cleared here) is bounced back (module docstring);
    x, v [µm/τ] updated in place, -m Δv [k_BT τ/µm] added to the triangle's vertices in
    ``vertex_impulse_fixed`` [vertex_count, 3] (units of impulse_quantum). counters[0] += bounces,
    counters[1] += fallbacks, counters[2] += particles near a cell whose candidate radius exceeded
    ``list_cutoff`` [µm]."""
    i = wp.tid()
    kind = particle_type[i]
    if not is_fluid(kind):
        return
    key = first_crossing[i]
    if key != NO_CROSSING:
        first_crossing[i] = NO_CROSSING
    xo = x_old[i]
    replica = particle_replica[i]
    if replica < replica_active.shape[0]:
        if replica_active[replica] == 0:
            return
    box = replica_box(box, replica)
    path = box_displacement(x[i] - xo, box)
    path_length = wp.length(path)
    near = bool(False)
    longest = float(0.0)
    first_cell = int(0)
    end_cell = int(0)  # the cells of this particle's replica (none if it has none)
    if replica + 1 < replica_cells.shape[0]:
        first_cell = replica_cells[replica]
        end_cell = replica_cells[replica + 1]
    for c in range(first_cell, end_cell):
        e = cell_extent[c]
        if wp.length(box_displacement(xo - cell_centre[c], box)) < e[0] + path_length + QUERY_MARGIN:
            near = True
            longest = wp.max(longest, e[2] + 3.0 * e[1])
    if not near:
        return
    reach = path_length + QUERY_MARGIN
    if longest + reach > list_cutoff:
        wp.atomic_add(counters, 2, wp.int64(1))
    if key == NO_CROSSING:
        return
    best_t, best_s, w, best_sigma, best_k, contact, v_new, p, normal = first_leg(
        key, xo, path, side_of(kind), v[i], dt, tri_vertices, vertex_offset, x_old, x, box)
    la = tri_vertices[best_t, 0]
    lb = tri_vertices[best_t, 1]
    lc = tri_vertices[best_t, 2]
    ia = vertex_offset + la
    ib = vertex_offset + lb
    ic = vertex_offset + lc
    to_cell = lattice_vector(-best_k, box)
    vi = v[i]
    second = reach + wp.length(p - contact)
    if longest + second > list_cutoff:
        wp.atomic_add(counters, 2, wp.int64(1))
    again = second_crossing[i]
    second_crossing[i] = 0
    margin = MEMBRANE_MARGIN + rounding_length(contact)
    if again != 0:
        p = w[0] * x[ia] + w[1] * x[ib] + w[2] * x[ic] + margin * normal
        wp.atomic_add(counters, 1, wp.int64(1))
    else:
        h = wp.dot(normal, p - x[ia])
        if wp.abs(h) < margin:  # ended (almost) on the contact plane: a late contact
            p = p + (margin - h) * normal
    x[i] = wrap_position(p - to_cell, box)
    v[i] = v_new
    dp = particle_mass[i] * (v_new - vi)
    for k in range(3):
        total = fixed_point(-dp[k], impulse_quantum)
        ja = fixed_point(-w[0] * dp[k], impulse_quantum)
        jb = fixed_point(-w[1] * dp[k], impulse_quantum)
        wp.atomic_add(vertex_impulse_fixed, la, k, ja)
        wp.atomic_add(vertex_impulse_fixed, lb, k, jb)
        wp.atomic_add(vertex_impulse_fixed, lc, k, total - ja - jb)  # the three sum exactly to -Δp
    wp.atomic_add(counters, 0, wp.int64(1))


@wp.kernel
def apply_vertex_impulses(
    vertex_offset: int,
    particle_mass: wp.array(dtype=float),
    impulse_quantum: float,
    # outputs
    vertex_impulse_fixed: wp.array2d(dtype=wp.int64),
    v: wp.array(dtype=wp.vec3),
):
    """v [µm/τ] of membrane vertex tid += its summed impulse / mass; the sums are cleared."""
    m = wp.tid()
    j = wp.vec3(float(vertex_impulse_fixed[m, 0]), float(vertex_impulse_fixed[m, 1]),
                float(vertex_impulse_fixed[m, 2]))
    if j == wp.vec3(0.0):
        return
    v[vertex_offset + m] = v[vertex_offset + m] + (impulse_quantum / particle_mass[vertex_offset + m]) * j
    for k in range(3):
        vertex_impulse_fixed[m, k] = wp.int64(0)


@wp.kernel
def shift_cells(
    vertex_offset: int,
    vertex_cell: wp.array(dtype=wp.int32),
    cell_vertex_offsets: wp.array(dtype=wp.int32),
    cell_shift: wp.array(dtype=wp.vec3i),
    cell_replica: wp.array(dtype=wp.int32),
    box: Box,
    # outputs
    x: wp.array(dtype=wp.vec3),
    cell_lattice_offset: wp.array(dtype=wp.vec3i),
):
    """X -= T(cell_shift) for every vertex: a cell whose centre left the box moves back as a whole;
    the cell's first vertex adds the shift to its running ``cell_lattice_offset`` (unwrapped =
    x + T(offset))."""
    m = wp.tid()
    c = vertex_cell[m]
    k = cell_shift[c]
    if k[0] != 0 or k[1] != 0 or k[2] != 0:
        x[vertex_offset + m] = x[vertex_offset + m] - lattice_vector(k, replica_box(box, cell_replica[c]))
        if m == cell_vertex_offsets[c]:
            cell_lattice_offset[c] = cell_lattice_offset[c] + k


@wp.kernel
def wrap_cells(
    x: wp.array(dtype=wp.vec3),
    vertex_offset: int,
    vertex_cell: wp.array(dtype=wp.int32),
    cell_shift: wp.array(dtype=wp.vec3i),
    cell_replica: wp.array(dtype=wp.int32),
    box: Box,
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """Labelling-mesh point of vertex m: X - T(n_c) [µm], its cell brought into the box as a whole."""
    m = wp.tid()
    c = vertex_cell[m]
    points[m] = x[vertex_offset + m] - lattice_vector(cell_shift[c], replica_box(box, cell_replica[c]))


@wp.kernel
def mark_fluid_outer(particle_type: wp.array(dtype=wp.int32)):
    """Every fluid particle FLUID_OUTER: the labelling then marks those inside a cell."""
    i = wp.tid()
    if is_fluid(particle_type[i]):
        particle_type[i] = FLUID_OUTER


@wp.kernel
def mark_fluid_inside(
    mesh: wp.uint64,
    x: wp.array(dtype=wp.vec3),
    particle_replica: wp.array(dtype=wp.int32),
    replica: int,
    cell_radius: float,
    box: Box,
    # outputs
    particle_type: wp.array(dtype=wp.int32),
):
    """FLUID_INNER for the fluid particles of ``replica`` inside a cell of ``mesh`` (search-mesh
    coordinates, built with winding-number support): generalised winding number > 1/2 at an image
    within ``cell_radius`` [µm] (the largest vertex distance from a cell centre) of the box."""
    i = wp.tid()
    if not is_fluid(particle_type[i]) or particle_replica[i] != replica:
        return
    box = replica_box(box, replica)
    xi = x[i]
    reach = cell_radius + QUERY_MARGIN
    ax = image_range(xi[0], reach, box.lengths[0], box.periodic[0])
    for a in range(ax[0], ax[1] + 1):
        ay = image_range(xi[1] - float(a) * box.shift, reach, box.lengths[1], box.periodic[1])
        for b in range(ay[0], ay[1] + 1):
            az = image_range(xi[2], reach, box.lengths[2], box.periodic[2])
            for c in range(az[0], az[1] + 1):
                q = xi - lattice_vector(wp.vec3i(a, b, c), box)
                hit = wp.mesh_query_point_sign_winding_number(mesh, q, 2.0 * reach)
                if hit.result and hit.sign < 0.0:
                    particle_type[i] = FLUID_INNER


def _mesh_indices(triangles: np.ndarray, device) -> wp.array:
    """Triangle indices flattened for wp.Mesh, int32 [3 n_tri]."""
    return wp.array(np.ascontiguousarray(triangles, dtype=np.int32).ravel(), dtype=wp.int32, device=device)


class MembraneBounce:
    """Bounce-back at the membranes of all cells, the per-cell reductions of a step, recentring, and
    the inside/outside labelling of the fluid.

    Args:
        tri_vertices: membrane-local vertex ids of every triangle of every cell, [n_tri, 3] int
            (numpy or wp.array, e.g. ``MembraneModel.tri_vertices``), outward oriented, each cell's
            triangles contiguous.
        vertex_cell: cell of each membrane vertex, [vertex_count] int, non-decreasing (cells contiguous).
        vertex_offset: particle index of membrane vertex 0.
        box: the simulation :class:`~neighbours.Box`.
        impulse_quantum: fixed-point quantum of the vertex impulse sums [k_BT τ/µm].
        cell_replica: replica of each cell, [cell_count] int, non-decreasing (default: all 0); a
            fluid particle meets the cells of its replica only, in that replica's box.
        particle_count: size of the particle arrays, to allocate the per-particle crossing keys here
            rather than at the first ``bounce`` (which may be inside a graph capture).

    Attributes:
        counters: int64 [3]: bounces, fallbacks, particles whose candidate radius exceeded the list
            cutoff (accumulated; zero them to restart the count).
        cell_lattice_offset: vec3i [cell_count], lattice images the cells were moved back by
            (``recentre``): the unwrapped position of a vertex is x + T(offset).
        cell_area [µm²], cell_volume [µm³], cell_centre [µm], cell_extent (reach, displacement,
            longest edge) [µm], cell_shift: the per-cell pass of ``measure`` (``kernels/membrane_cells``).
        vertex_impulse_fixed: int64 [vertex_count, 3], impulse sums of a step (cleared when applied).
    """

    def __init__(self, tri_vertices, vertex_cell, vertex_offset: int, box: Box, device="cpu",
                 impulse_quantum: float = IMPULSE_QUANTUM, cell_replica=None, particle_count: int = 0):
        self.device = wp.get_device(device)
        tri = np.asarray(tri_vertices.numpy() if isinstance(tri_vertices, wp.array) else tri_vertices)
        cell = np.asarray(vertex_cell.numpy() if isinstance(vertex_cell, wp.array) else vertex_cell)
        if np.any(np.diff(cell) < 0) or cell[0] != 0:
            raise ValueError("vertex_cell must be non-decreasing from 0 (each cell's vertices contiguous)")
        self.box, self.vertex_offset, self.impulse_quantum = box, int(vertex_offset), float(impulse_quantum)
        self.vertex_count, self.cell_count = len(cell), int(cell[-1]) + 1
        self._tri = tri.astype(np.int32)
        self._tri_cell = cell[self._tri[:, 0]]
        if np.any(np.diff(self._tri_cell) < 0):
            raise ValueError("tri_vertices must list each cell's triangles contiguously, cell by cell")
        self._cell_first = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=self.cell_count))])
        tri_first = np.concatenate([[0], np.cumsum(np.bincount(self._tri_cell, minlength=self.cell_count))])
        arr = lambda a, dtype=wp.int32: wp.array(np.ascontiguousarray(a), dtype=dtype, device=self.device)  # noqa: E731
        self.tri_vertices = arr(self._tri)
        self.vertex_cell = arr(cell.astype(np.int32))
        self.cell_vertex_offsets = arr(self._cell_first.astype(np.int32))
        self.cell_tri_offsets = arr(tri_first.astype(np.int32))
        cell_rep = np.zeros(self.cell_count, np.int32) if cell_replica is None else np.asarray(cell_replica, np.int32)
        if cell_rep.shape != (self.cell_count,) or np.any(np.diff(cell_rep) < 0) or cell_rep.min() < 0:
            raise ValueError("cell_replica must give each cell's replica, non-decreasing from >= 0")
        self.cell_replica = arr(cell_rep)
        self.replica_cells = arr(np.searchsorted(cell_rep, np.arange(cell_rep.max() + 2)).astype(np.int32))
        owner = self._tri[:, 0]  # triangles by their first vertex, the one that searches for them
        self.owned_tris = arr(np.argsort(owner, kind="stable").astype(np.int32))
        self.owned_tri_offsets = arr(np.concatenate(
            [[0], np.cumsum(np.bincount(owner, minlength=self.vertex_count))]).astype(np.int32))
        self.first_crossing = self._no_crossings(particle_count)
        self.second_crossing = wp.zeros(particle_count, dtype=wp.int32, device=self.device)
        self.cell_area = wp.zeros(self.cell_count, dtype=float, device=self.device)
        self.cell_volume = wp.zeros(self.cell_count, dtype=float, device=self.device)
        self.cell_centre = wp.zeros(self.cell_count, dtype=wp.vec3, device=self.device)
        self.cell_extent = wp.zeros(self.cell_count, dtype=wp.vec3, device=self.device)
        self.cell_shift = wp.zeros(self.cell_count, dtype=wp.vec3i, device=self.device)
        self.vertex_impulse_fixed = wp.zeros((self.vertex_count, 3), dtype=wp.int64, device=self.device)
        self.counters = wp.zeros(3, dtype=wp.int64, device=self.device)
        self._all_active = wp.zeros(0, dtype=wp.int32, device=self.device)  # empty: every replica active
        self.cell_lattice_offset = wp.zeros(self.cell_count, dtype=wp.vec3i, device=self.device)

    def _no_crossings(self, particle_count: int) -> wp.array:
        return wp.full(particle_count, NO_CROSSING, dtype=wp.int64, device=self.device)

    def measure(self, x_old: wp.array, x: wp.array, cell_area: wp.array = None, cell_volume: wp.array = None):
        """The per-cell pass (one tiled launch): area and volume of x (into ``cell_area``/``cell_volume``
        if given, e.g. the MembraneModel's, else this object's), centre, extent and image shift."""
        wp.launch_tiled(measure_cells, dim=[self.cell_count],
                        inputs=[x_old, x, self.vertex_offset, self.cell_vertex_offsets, self.tri_vertices,
                                self.cell_tri_offsets, self.cell_replica, self.box],
                        outputs=[self.cell_area if cell_area is None else cell_area,
                                 self.cell_volume if cell_volume is None else cell_volume,
                                 self.cell_centre, self.cell_extent, self.cell_shift],
                        block_dim=CELL_BLOCK, device=self.device)

    def bounce(self, particle_type: wp.array, particle_replica: wp.array, particle_mass: wp.array,
               x_old: wp.array, x: wp.array, v: wp.array, dt: float, neighbours, measured: bool = False,
               replica_active: wp.array = None):
        """Bounce the fluid particles of one step [dt τ] off the membranes and give the momentum to the
        vertices (their v changes by impulse / mass).

        Args (per particle, [particle_count]): particle_type, particle_replica int32; particle_mass
        [k_BT τ²/µm²]; x_old [µm] positions at the start of the step (membrane vertices included);
        x [µm] positions after the drift, fluid wrapped into the box, updated in place; v [µm/τ] the
        velocities of the drift, updated in place (bounced fluid particles, membrane vertices).
        neighbours: the Verlet list (``index`` [capacity, N], ``count`` [N], ``cutoff`` [µm]), valid
        at x_old (every particle within skin/2 of its build position). measured: ``measure(x_old, x)``
        already ran this step. replica_active: int32 [replicas], 0 for a frozen replica (its particles are
        not bounced; default: all active).
        """
        if not measured:
            self.measure(x_old, x)
        if self.first_crossing.shape[0] != len(particle_type):
            self.first_crossing = self._no_crossings(len(particle_type))
            self.second_crossing = wp.zeros(len(particle_type), dtype=wp.int32, device=self.device)
        active = self._all_active if replica_active is None else replica_active
        wp.launch(find_first_crossings, (neighbours.index.shape[0], self.vertex_count),
                  inputs=[particle_type, particle_replica, active, x_old, x, neighbours.index, neighbours.count,
                          self.tri_vertices, self.owned_tri_offsets, self.owned_tris, self.vertex_cell,
                          self.cell_extent, self.vertex_offset, self.box],
                  outputs=[self.first_crossing], device=self.device)
        wp.launch(find_second_crossings, (neighbours.index.shape[0], self.vertex_count),
                  inputs=[particle_type, particle_replica, x_old, x, v, neighbours.index, neighbours.count,
                          self.tri_vertices, self.owned_tri_offsets, self.owned_tris, self.vertex_cell,
                          self.cell_extent, self.vertex_offset, self.box, float(dt), self.first_crossing],
                  outputs=[self.second_crossing], device=self.device)
        wp.launch(bounce_off_membranes, len(particle_type),
                  inputs=[particle_type, particle_replica, active, particle_mass, x_old, float(neighbours.cutoff),
                          self.tri_vertices, self.replica_cells, self.vertex_offset, self.cell_centre,
                          self.cell_extent, self.box, float(dt), self.impulse_quantum],
                  outputs=[x, v, self.vertex_impulse_fixed, self.counters, self.first_crossing,
                           self.second_crossing], device=self.device)
        wp.launch(apply_vertex_impulses, self.vertex_count,
                  inputs=[self.vertex_offset, particle_mass, self.impulse_quantum],
                  outputs=[self.vertex_impulse_fixed, v], device=self.device)

    def recentre(self, x: wp.array, measured: bool = False):
        """Move every cell whose centre left the box back by a lattice vector, as a whole (positions
        x [µm] in place; ``cell_lattice_offset`` keeps count). Keeps unwrapped coordinates small, where
        float32 resolves the 0.4 µm bonds; run it where no step's x_old is pending. measured: the
        vertices have not moved since this step's ``measure`` (its ``cell_shift`` is current)."""
        if not measured:
            self.measure(x, x)
        wp.launch(shift_cells, self.vertex_count,
                  inputs=[self.vertex_offset, self.vertex_cell, self.cell_vertex_offsets, self.cell_shift,
                          self.cell_replica, self.box],
                  outputs=[x, self.cell_lattice_offset], device=self.device)

    def label_fluid(self, particle_type: wp.array, particle_replica: wp.array, x: wp.array):
        """Set every fluid particle's type to FLUID_INNER if it lies inside a cell of its replica at the
        current vertex positions x [µm], else FLUID_OUTER (the cytosol fill; synchronises the host)."""
        points = wp.zeros(self.vertex_count, dtype=wp.vec3, device=self.device)
        self.measure(x, x)
        wp.launch(wrap_cells, self.vertex_count,
                  inputs=[x, self.vertex_offset, self.vertex_cell, self.cell_shift, self.cell_replica, self.box],
                  outputs=[points], device=self.device)
        radius = float(self.cell_extent.numpy()[:, 0].max())
        wp.launch(mark_fluid_outer, len(particle_type), inputs=[particle_type], device=self.device)
        cell_replica = particle_replica.numpy()[self.vertex_offset + self._cell_first[:-1]]
        tri_replica = cell_replica[self._tri_cell]
        meshes = []  # alive until the launches are done
        for replica in np.unique(cell_replica):
            meshes.append(wp.Mesh(points=points, indices=_mesh_indices(self._tri[tri_replica == replica], self.device),
                                  support_winding_number=True))
            wp.launch(mark_fluid_inside, len(particle_type),
                      inputs=[meshes[-1].id, x, particle_replica, int(replica), radius, self.box],
                      outputs=[particle_type], device=self.device)
        wp.synchronize_device(self.device)
