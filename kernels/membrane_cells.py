"""One pass of per-cell reductions over the membrane, shared by the bounce, the area/volume constraint
and the recentring: each cell's area A, enclosed volume V, vertex mean, the reach of its vertices,
its longest edge, and the lattice image of its centre.

One block per cell (``wp.launch_tiled``, ``CELL_BLOCK`` threads; Warp runs it on the CPU with one
thread per block): thread ``lane`` visits the cell's vertices ``lane, lane + block_dim, ...`` and its
triangles likewise, in a fixed order, and the block combines the per-thread partials with
``wp.tile_sum`` / ``wp.tile_max``, a fixed-shape tree, so the sums are bitwise reproducible for a given
block size (no float atomics). Maxima are exact in any order.

    A = Σ_t |(x_b − x_a) × (x_c − x_a)| / 2,     V = Σ_t (x_a − o) · ((x_b − o) × (x_c − o)) / 6

with the origin o the cell's vertex mean (V is origin-free for a closed mesh; o keeps float32 precision
for cells far from the origin). Units: whatever the caller uses (warpdld: µm).
"""
from typing import Any

import warp as wp

from .neighbours import Box, replica_box

#: Threads per cell on CUDA (the CPU runs one).
CELL_BLOCK = 256


@wp.func
def image_index(p: wp.vec3, box: Box) -> wp.vec3i:
    """The lattice image k with p - T(k) in the box (0 along bounded axes)."""
    kx = int(0)
    if box.periodic[0] == 1:
        kx = int(wp.floor(p[0] / box.lengths[0]))
    ky = int(0)
    if box.periodic[1] == 1:
        ky = int(wp.floor((p[1] - float(kx) * box.shift) / box.lengths[1]))
    kz = int(0)
    if box.periodic[2] == 1:
        kz = int(wp.floor(p[2] / box.lengths[2]))
    return wp.vec3i(kx, ky, kz)


@wp.kernel
def measure_cells(
    x_old: wp.array(dtype=Any),
    x: wp.array(dtype=Any),
    vertex_offset: int,
    cell_vertex_offsets: wp.array(dtype=wp.int32),
    tri_vertices: wp.array2d(dtype=wp.int32),
    cell_tri_offsets: wp.array(dtype=wp.int32),
    cell_replica: wp.array(dtype=wp.int32),
    box: Box,
    # outputs
    cell_area: wp.array(dtype=Any),
    cell_volume: wp.array(dtype=Any),
    cell_centre: wp.array(dtype=wp.vec3),
    cell_extent: wp.array(dtype=wp.vec3),
    cell_shift: wp.array(dtype=wp.vec3i),
):
    """Per cell c (one block): A, V of x; centre = vertex mean of x; extent = (largest distance of a
    vertex, old or new, from the centre; largest vertex displacement |x − x_old|; longest edge of x);
    shift = lattice image of the centre (zero while it is in the box). Vertex m is particle
    ``vertex_offset + m``; the cell's vertices and triangles are contiguous."""
    c, lane = wp.tid()
    lanes = wp.block_dim()
    first = cell_vertex_offsets[c]
    last = cell_vertex_offsets[c + 1]
    zero_v = x[vertex_offset + first] * type(x[vertex_offset + first][0])(0.0)
    zero = zero_v[0]
    partial = zero_v
    for m in range(first + lane, last, lanes):
        partial = partial + x[vertex_offset + m]
    centre = wp.tile_extract(wp.tile_sum(wp.tile(partial, preserve_type=True)), 0) / type(zero)(last - first)
    radius = zero
    displacement = zero
    for m in range(first + lane, last, lanes):
        xo = x_old[vertex_offset + m]
        xn = x[vertex_offset + m]
        radius = wp.max(radius, wp.max(wp.length(xo - centre), wp.length(xn - centre)))
        displacement = wp.max(displacement, wp.length(xn - xo))
    area = zero
    volume = zero
    edge = zero
    for t in range(cell_tri_offsets[c] + lane, cell_tri_offsets[c + 1], lanes):
        xa = x[vertex_offset + tri_vertices[t, 0]] - centre
        xb = x[vertex_offset + tri_vertices[t, 1]] - centre
        xc = x[vertex_offset + tri_vertices[t, 2]] - centre
        area = area + type(zero)(0.5) * wp.length(wp.cross(xb - xa, xc - xa))
        volume = volume + wp.dot(xa, wp.cross(xb, xc)) / type(zero)(6.0)
        edge = wp.max(edge, wp.max(wp.length(xb - xa), wp.max(wp.length(xc - xb), wp.length(xa - xc))))
    area_sum = wp.tile_sum(wp.tile(area))
    volume_sum = wp.tile_sum(wp.tile(volume))
    radius_max = wp.tile_max(wp.tile(radius))
    displacement_max = wp.tile_max(wp.tile(displacement))
    edge_max = wp.tile_max(wp.tile(edge))
    if lane == 0:
        cell_area[c] = wp.tile_extract(area_sum, 0)
        cell_volume[c] = wp.tile_extract(volume_sum, 0)
        centre32 = wp.vec3(float(centre[0]), float(centre[1]), float(centre[2]))
        cell_centre[c] = centre32
        cell_extent[c] = wp.vec3(float(wp.tile_extract(radius_max, 0)), float(wp.tile_extract(displacement_max, 0)),
                                 float(wp.tile_extract(edge_max, 0)))
        cell_shift[c] = image_index(centre32, replica_box(box, cell_replica[c]))
