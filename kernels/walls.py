"""Solid walls: signed distance of posts and plates, reflection at their surfaces, and the adaptive
near-wall forces (shear force for no-slip, density correction) of Fedosov & Karniadakis, J. Comput.
Phys. 228, 1157 (2009).

Conventions (µm): the periodic cell is [0, Lx) × [0, Ly) with the lattice translations (Lx, s, 0) and
(0, Ly, 0), s = row shift Δλ (as in :mod:`neighbours`); posts are prisms along z whose cross-section is
centred at ``post_centre`` in every lattice image; plates fill z < z_bottom and z > z_top. The signed
distance d(x) is positive in the fluid and negative inside a solid; the surface normal n = ∇d points
into the fluid. ``surface`` ids: 0 bottom plate, 1 top plate, 2 post.

Near-wall bins (one set per replica): a particle within ``bin_reach`` of a surface belongs to the patch
cell (a coarse grid of size ``patch_um`` over the cell) of its nearest surface point, on its surface,
and to the distance layer floor(d / layer_um). Sums over a bin are accumulated in 64-bit fixed point
with integer atomics, so they are exact and independent of the order of the threads: a run is
reproducible from its seed on any device.
"""
from typing import Any

import warp as wp

from .neighbours import Box, replica_box, wrap_position
from .particle_types import MEMBRANE, WALL, is_fluid

SURFACE_BOTTOM = wp.constant(0)
SURFACE_TOP = wp.constant(1)
SURFACE_POST = wp.constant(2)
SURFACE_COUNT = 3

#: Post cross-section kernel ids; :data:`warpdld.geometry.POST_SECTIONS` maps scene names to them.
SECTION_CIRCLE = wp.constant(0)

FAR = wp.constant(1.0e30)
SURFACE_MARGIN = wp.constant(1.0e-5)  # µm, above float32 resolution at |x| ~ 100 µm
#: Fixed-point quantum of the bin sums: 2^-32 of the reference scale (velocity or count) per unit.
FIXED_SCALE = wp.constant(4294967296.0)


@wp.struct
class Solids:
    """The solids of one cell. cell [µm] (Lx, Ly); shift [µm] row shift of the x image; has_post,
    has_plates: 0/1; post_shape: SECTION_* id; post_centre [µm]; post_size [µm] (diameter of a circle);
    z_bottom, z_top [µm]: the plate surfaces."""

    cell: wp.vec2
    shift: float
    has_post: wp.int32
    post_shape: wp.int32
    post_centre: wp.vec2
    post_size: float
    has_plates: wp.int32
    z_bottom: float
    z_top: float


@wp.func
def replica_solids(solids: Solids, box: Box, rep: int) -> Solids:
    """The solids of replica ``rep``: its own row shift places its post lattice (``box``'s
    per-replica shifts; ``solids`` itself when the box has none)."""
    if rep >= box.replica_shift.shape[0]:
        return solids
    r = Solids()
    r.cell = solids.cell
    r.shift = box.replica_shift[rep]
    r.has_post = solids.has_post
    r.post_shape = solids.post_shape
    r.post_centre = solids.post_centre
    r.post_size = solids.post_size
    r.has_plates = solids.has_plates
    r.z_bottom = solids.z_bottom
    r.z_top = solids.z_top
    return r


@wp.func
def section_distance(shape: wp.int32, p: wp.vec2, size: float):
    """Signed distance [µm] of the point p (relative to the post axis) from the cross-section, and its
    unit gradient. A new cross-section is one more branch here and one entry in POST_SECTIONS."""
    if shape == SECTION_CIRCLE:
        r = wp.length(p)
        g = wp.vec2(1.0, 0.0)
        if r > 1.0e-12:
            g = p / r
        return r - 0.5 * size, g
    return FAR, wp.vec2(1.0, 0.0)


@wp.func
def post_distance(x: wp.vec3, solids: Solids):
    """Signed distance [µm] to the nearest lattice image of the post, and the normal (vec3, z = 0)."""
    lx = solids.cell[0]
    ly = solids.cell[1]
    i0 = wp.round((x[0] - solids.post_centre[0]) / lx)
    best = float(FAR)
    best_g = wp.vec2(1.0, 0.0)
    # the nearest image in x need not be the nearest one once y is shifted: try the two beside it
    for k in range(3):
        i = i0 + float(k - 1)
        cx = solids.post_centre[0] + i * lx
        cy = solids.post_centre[1] + i * solids.shift
        j = wp.round((x[1] - cy) / ly)
        d, g = section_distance(solids.post_shape, wp.vec2(x[0] - cx, x[1] - cy - j * ly),
                                solids.post_size)
        if d < best:
            best = d
            best_g = g
    return best, wp.vec3(best_g[0], best_g[1], 0.0)


@wp.func
def nearest_surface(x: wp.vec3, solids: Solids):
    """(d, n, surface): signed distance [µm] to the solids (their union: the smallest of the
    per-solid distances), the unit normal into the fluid and the SURFACE_* id of the nearest solid."""
    d = float(FAR)
    n = wp.vec3(0.0, 0.0, 1.0)
    s = int(-1)
    if solids.has_plates == 1:
        d = x[2] - solids.z_bottom
        s = SURFACE_BOTTOM
        d_top = solids.z_top - x[2]
        if d_top < d:
            d = d_top
            n = wp.vec3(0.0, 0.0, -1.0)
            s = SURFACE_TOP
    if solids.has_post == 1:
        d_post, n_post = post_distance(x, solids)
        if d_post < d:
            d = d_post
            n = n_post
            s = SURFACE_POST
    return d, n, s


@wp.kernel
def eval_surface_distance(
    x: wp.array(dtype=wp.vec3),
    solids: Solids,
    # outputs
    distance: wp.array(dtype=float),
    normal: wp.array(dtype=wp.vec3),
    surface: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    d, n, s = nearest_surface(x[i], solids)
    distance[i] = d
    normal[i] = n
    surface[i] = s


@wp.func
def fixed_point(value: float, quantum: float) -> wp.int64:
    """value / quantum rounded to a 64-bit integer (sums of these are exact and order independent)."""
    return wp.int64(wp.round(value / quantum))


@wp.func
def is_due(step_counter: wp.array(dtype=wp.int32), interval: int) -> bool:
    """True on the steps that are multiples of interval (read on the device, so graphs can capture it)."""
    return step_counter[0] % interval == 0


@wp.kernel
def reflect_at_surfaces(
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    solids: Solids,
    box: Box,
    # outputs
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    counters: wp.array(dtype=wp.int64),
):
    """Specular reflection of every moving particle found inside a solid: the position is mirrored
    across the surface (plus SURFACE_MARGIN) and the velocity's normal component reversed, repeated for
    the concave corner between two solids. counters[0] += particles found inside; counters[1] +=
    particles still inside after four mirrorings, then put 1e-4 µm outside along the normal (expected 0)."""
    i = wp.tid()
    rep = particle_replica[i]
    if particle_type[i] == WALL or replica_active[rep] == 0:  # a frozen replica does not move
        return
    solids = replica_solids(solids, box, rep)
    box = replica_box(box, rep)
    xi = x[i]
    d, n, s = nearest_surface(xi, solids)
    if d >= 0.0:
        return
    wp.atomic_add(counters, 0, wp.int64(1))
    vi = v[i]
    for _ in range(4):
        xi = xi - (2.0 * d - SURFACE_MARGIN) * n  # the margin keeps float32 rounding from landing on d < 0
        vn = wp.dot(vi, n)
        if vn < 0.0:
            vi = vi - (2.0 * vn) * n
        d, n, s = nearest_surface(xi, solids)
        if d >= 0.0:
            break
    if d < 0.0:
        xi = xi + (1.0e-4 - d) * n
        wp.atomic_add(counters, 1, wp.int64(1))
    if particle_type[i] == MEMBRANE:  # cells stay contiguous (unwrapped)
        x[i] = xi
    else:
        x[i] = wrap_position(xi, box)
    v[i] = vi


@wp.kernel
def count_inside_solids(
    x: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    solids: Solids,
    box: Box,
    # outputs
    count: wp.array(dtype=wp.int64),
):
    """count[0] += moving particles with d < 0 (a check: reflection should leave none)."""
    i = wp.tid()
    if particle_type[i] == WALL:
        return
    d, n, s = nearest_surface(x[i], replica_solids(solids, box, particle_replica[i]))
    if d < 0.0:
        wp.atomic_add(count, 0, wp.int64(1))


@wp.struct
class WallBins:
    """Near-wall bins. patch_um [µm]: patch cell size; patch_dims: cells per axis; layer_um [µm]: layer
    width; inner_layers: forced layers (they cover [0, cutoff)); layers: inner plus the reference layers
    used only in the fit of the near-wall profile; min_count: samples a bin needs to be used;
    density_layer_um [µm], density_layers: the finer layers over [0, cutoff) of the density force."""

    patch_um: wp.vec3
    patch_dims: wp.vec3i
    layer_um: float
    inner_layers: wp.int32
    layers: wp.int32
    min_count: wp.int64
    density_layer_um: float
    density_layers: wp.int32


@wp.func
def patch_cell(p: wp.vec3, bins: WallBins, box: Box) -> int:
    q = wrap_position(p, box)
    ix = wp.clamp(int(wp.floor(q[0] / bins.patch_um[0])), 0, bins.patch_dims[0] - 1)
    iy = wp.clamp(int(wp.floor(q[1] / bins.patch_um[1])), 0, bins.patch_dims[1] - 1)
    iz = wp.clamp(int(wp.floor(q[2] / bins.patch_um[2])), 0, bins.patch_dims[2] - 1)
    return (ix * bins.patch_dims[1] + iy) * bins.patch_dims[2] + iz


@wp.func
def wall_bin(x: wp.vec3, replica: int, solids: Solids, bins: WallBins, box: Box):
    """(bin id or −1, layer, d, n, surface) of a particle at x: bin id over
    [replica][surface][patch cell][layer]."""
    solids = replica_solids(solids, box, replica)
    box = replica_box(box, replica)
    d, n, s = nearest_surface(x, solids)
    layer = int(-1)
    b = int(-1)
    if d >= 0.0 and s >= 0:
        layer = int(d / bins.layer_um)
        if layer < bins.layers:
            cells = bins.patch_dims[0] * bins.patch_dims[1] * bins.patch_dims[2]
            b = (((replica * SURFACE_COUNT + s) * cells + patch_cell(x - d * n, bins, box)) * bins.layers
                 + layer)
    return b, layer, d, n, s


@wp.kernel
def accumulate_wall_bins(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    solids: Solids,
    bins: WallBins,
    box: Box,
    velocity_quantum: float,
    length_quantum: float,
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
    density_counts: wp.array(dtype=wp.int64),
):
    """Per bin: Σv_x, Σv_y, Σv_z (fixed point, quantum velocity_quantum), Σd (length_quantum), count;
    per (replica, surface, density layer): count; over fluid particles."""
    i = wp.tid()
    if not is_fluid(particle_type[i]) or not is_due(step_counter, interval):
        return
    rep = particle_replica[i]
    if replica_active[rep] == 0:
        return
    b, layer, d, n, s = wall_bin(x[i], rep, solids, bins, box)
    if b < 0:
        return
    k = int(d / bins.density_layer_um)
    if k < bins.density_layers:
        wp.atomic_add(density_counts, (rep * SURFACE_COUNT + s) * bins.density_layers + k, wp.int64(1))
    vi = v[i]
    for c in range(3):
        wp.atomic_add(sums, b, c, fixed_point(vi[c], velocity_quantum))
    wp.atomic_add(sums, b, 3, fixed_point(d, length_quantum))
    wp.atomic_add(sums, b, 4, wp.int64(1))


@wp.kernel
def update_shear_forces(
    bins: WallBins,
    surface_velocity: wp.array(dtype=wp.vec3),
    gain: float,
    velocity_quantum: float,
    length_quantum: float,
    replica_active: wp.array(dtype=wp.int32),
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
    shear_force: wp.array(dtype=wp.vec3),
):
    """One thread per (replica, surface, patch cell). Fits u(d) = c0 + c1 d + c2 d² (weighted least
    squares, each component) to the mean velocities of its layers; the no-slip target of an inner
    layer is the fit with its intercept c0 replaced by the surface's velocity u_s (0 for resting
    walls), u_s + c1 d + c2 d², and its force moves by gain × (target − mean) (Fedosov & Karniadakis
    2009: F ← F + C (v_target − v)). Clears the sums. A frozen replica's forces and sums stay as they
    are (its window may hold samples from before the freeze)."""
    t = wp.tid()
    if not is_due(step_counter, interval):
        return
    cells = bins.patch_dims[0] * bins.patch_dims[1] * bins.patch_dims[2]
    if replica_active[t / (cells * SURFACE_COUNT)] == 0:
        return
    u_surface = surface_velocity[(t / cells) % SURFACE_COUNT]  # t = (replica, surface, patch cell)
    first = t * bins.layers
    m = wp.mat33()
    r0 = wp.vec3()
    r1 = wp.vec3()
    r2 = wp.vec3()
    used = int(0)
    for k in range(bins.layers):
        cnt = sums[first + k, 4]
        if cnt >= bins.min_count:
            w = float(cnt)
            u = wp.vec3(float(sums[first + k, 0]), float(sums[first + k, 1]), float(sums[first + k, 2])) \
                * (velocity_quantum / w)
            d = float(sums[first + k, 3]) * length_quantum / w
            basis = wp.vec3(1.0, d, d * d)
            m += w * wp.outer(basis, basis)
            r0 += (w * basis[0]) * u
            r1 += (w * basis[1]) * u
            r2 += (w * basis[2]) * u
            used += 1
    if used >= 3:
        inv = wp.inverse(m)
        c1 = inv[1, 0] * r0 + inv[1, 1] * r1 + inv[1, 2] * r2
        c2 = inv[2, 0] * r0 + inv[2, 1] * r1 + inv[2, 2] * r2
        for k in range(bins.inner_layers):
            cnt = sums[first + k, 4]
            if cnt >= bins.min_count:
                w = float(cnt)
                u = wp.vec3(float(sums[first + k, 0]), float(sums[first + k, 1]),
                            float(sums[first + k, 2])) * (velocity_quantum / w)
                d = float(sums[first + k, 3]) * length_quantum / w
                shear_force[first + k] = shear_force[first + k] + gain * ((c1 * d + c2 * (d * d) + u_surface) - u)
    for k in range(bins.layers):
        for c in range(5):
            sums[first + k, c] = wp.int64(0)


@wp.kernel
def update_density_forces(
    bins: WallBins,
    layer_volume: wp.array(dtype=float),
    samples: wp.array(dtype=wp.int64),
    number_density: float,
    replica_gain: wp.array(dtype=float),
    replica_active: wp.array(dtype=wp.int32),
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    density_counts: wp.array(dtype=wp.int64),
    density_force: wp.array(dtype=float),
    layer_density: wp.array(dtype=float),
):
    """One thread per (replica, surface, density layer): the layer's number density n_k (count /
    samples / layer volume) moves the normal force by gain × (n_k/n − 1): a layer denser than the bulk
    is pushed away from the wall, a depleted one towards it (Fedosov & Karniadakis' boundary pressure
    force, made adaptive; gain per replica, its fluid's m c²). Clears the counts. A frozen replica's
    forces stay as they are (it sampled nothing)."""
    t = wp.tid()
    if not is_due(step_counter, interval):
        return
    s = (t / bins.density_layers) % SURFACE_COUNT
    rep = t / (bins.density_layers * SURFACE_COUNT)
    if replica_active[rep] == 0:
        return
    gain = replica_gain[rep]
    volume = layer_volume[s * bins.density_layers + t % bins.density_layers]
    if volume > 0.0 and samples[0] > wp.int64(0):
        n_k = float(density_counts[t]) / (float(samples[0]) * volume)
        layer_density[t] = n_k
        density_force[t] = density_force[t] + gain * (n_k / number_density - 1.0)
    density_counts[t] = wp.int64(0)


@wp.kernel
def apply_wall_forces(
    x: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    solids: Solids,
    bins: WallBins,
    box: Box,
    shear_force: wp.array(dtype=wp.vec3),
    density_force: wp.array(dtype=float),
    # outputs
    f: wp.array(dtype=wp.vec3),
):
    """f += the tangential part of the shear force of the particle's bin plus the normal density force
    of its density layer, for fluid particles within the cutoff (the inner layers)."""
    i = wp.tid()
    rep = particle_replica[i]
    if not is_fluid(particle_type[i]) or replica_active[rep] == 0:  # a frozen replica's forces are unused
        return
    b, layer, d, n, s = wall_bin(x[i], rep, solids, bins, box)
    if b < 0 or layer >= bins.inner_layers:
        return
    fs = shear_force[b]
    k = wp.min(int(d / bins.density_layer_um), bins.density_layers - 1)
    f[i] = f[i] + (fs - wp.dot(fs, n) * n) + density_force[(rep * SURFACE_COUNT + s) * bins.density_layers + k] * n


@wp.func
def count_sample(step_counter: wp.array(dtype=wp.int32), interval: int, start: int, samples: wp.array(dtype=wp.int64)):
    """samples[0] += 1 on the steps a sample is due, from step ``start`` on."""
    if is_due(step_counter, interval) and step_counter[0] >= start:
        samples[0] = samples[0] + wp.int64(1)


@wp.kernel
def count_samples(
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    start: int,
    # outputs
    samples: wp.array(dtype=wp.int64),
):
    count_sample(step_counter, interval, start, samples)


@wp.kernel
def count_samples_and_flag_updates(
    step_counter: wp.array(dtype=wp.int32),
    sample_interval: int,
    update_interval: int,
    lateral_interval: int,
    # outputs
    samples: wp.array(dtype=wp.int64),
    update_due: wp.array(dtype=wp.int32),
    lateral_due: wp.array(dtype=wp.int32),
):
    """One thread, first of the controllers' end-of-step launches: count this step's sample (from step
    0) and set the flags of the conditional graph nodes that run the
    window updates (``WallModel.update_drive``): 1 on the steps they are due, else 0."""
    count_sample(step_counter, sample_interval, 0, samples)
    update_due[0] = wp.where(is_due(step_counter, update_interval), 1, 0)
    lateral_due[0] = wp.where(is_due(step_counter, lateral_interval), 1, 0)


@wp.kernel
def reset_samples(
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    samples: wp.array(dtype=wp.int64),
):
    if is_due(step_counter, interval):
        samples[0] = wp.int64(0)


#: Consecutive particles per block of the per-replica fluid sums (``accumulate_fluid_pressure``,
#: ``accumulate_replica_velocity``), and the block's threads on CUDA (the CPU runs one per block).
SUM_CHUNK = wp.constant(1024)
SUM_BLOCK = 256


def sum_blocks(particle_count: int) -> int:
    """Blocks of a per-replica fluid sum over ``particle_count`` particles (``wp.launch_tiled`` dim)."""
    return max(1, (int(particle_count) + int(SUM_CHUNK) - 1) // int(SUM_CHUNK))


# Per-replica sums over the fluid. Every fluid particle adding its own int64 atomics to the same few
# addresses serialises them (issue 15's profile, session 23 on an H200: 0.31 of the flow-only step's
# 0.64 ms). One block sums SUM_CHUNK consecutive particles instead. A replica's particles fill one block
# of slots (the cell order is replica-major), so all but at most R - 1 chunks lie in one replica: the
# block finds that (wp.tile_min, wp.tile_max of the replica ids it read), sums with wp.tile_sum and adds
# one atomic per sum. A chunk of several replicas is read again per thread, flushing at each change of
# replica (right in any order). The sums are integers (fixed point), so either way they are exact and
# equal to one atomic per particle.

@wp.func
def fluid_terms(pressure_term: wp.vec2, quantum: float) -> wp.vec4l:
    """A fluid particle's terms of the wall-pressure sums: p/d² (fixed point) and 1 (its count)."""
    return wp.vec4l(fixed_point(pressure_term[0], quantum), wp.int64(1), wp.int64(0), wp.int64(0))


@wp.func
def fluid_terms(v: wp.vec3, quantum: float) -> wp.vec4l:  # noqa: F811 (an overload)
    """A fluid particle's terms of the drive's flux sums: v_x, v_y, v_z (fixed point) and 1."""
    return wp.vec4l(fixed_point(v[0], quantum), fixed_point(v[1], quantum), fixed_point(v[2], quantum),
                    wp.int64(1))


@wp.func
def flush_replica_sums(sums: wp.array2d(dtype=wp.int64), r: int, acc: wp.vec4l, columns: int):
    """sums[r, :columns] += acc's first ``columns`` (one atomic each), if it counted any particle."""
    if acc[columns - 1] > wp.int64(0):
        for k in range(columns):
            wp.atomic_add(sums, r, k, acc[k])


@wp.func
def add_replica_sums(
    values: wp.array(dtype=Any),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    quantum: float,
    due: bool,
    columns: int,
    block: int,
    lane: int,
    sums: wp.array2d(dtype=wp.int64),
):
    """Block ``block``'s part of the per-replica sums of ``fluid_terms`` (the first ``columns``, the
    last the count) over the fluid particles of active replicas, added to ``sums`` [replicas, columns]."""
    lanes = wp.block_dim()
    start = block * SUM_CHUNK
    end = wp.min(start + SUM_CHUNK, values.shape[0])
    lo = int(2147483647)
    hi = int(-1)
    acc = wp.vec4l()
    for i in range(start + lane, end, lanes):
        ri = particle_replica[i]
        lo = wp.min(lo, ri)
        hi = wp.max(hi, ri)
        if due and is_fluid(particle_type[i]) and replica_active[ri] != 0:
            acc = acc + fluid_terms(values[i], quantum)
    lo = wp.tile_extract(wp.tile_min(wp.tile(lo)), 0)
    hi = wp.tile_extract(wp.tile_max(wp.tile(hi)), 0)
    if lo == hi:
        total = wp.tile_extract(wp.tile_sum(wp.tile(acc, preserve_type=True)), 0)
        if lane == 0:
            flush_replica_sums(sums, lo, total, columns)
    elif due:
        r = int(-1)
        acc = wp.vec4l()
        for i in range(start + lane, end, lanes):
            ri = particle_replica[i]
            if ri != r:
                flush_replica_sums(sums, r, acc, columns)
                r = ri
                acc = wp.vec4l()
            if is_fluid(particle_type[i]) and replica_active[ri] != 0:
                acc = acc + fluid_terms(values[i], quantum)
        flush_replica_sums(sums, r, acc, columns)


@wp.kernel
def accumulate_fluid_pressure(
    pressure_terms: wp.array(dtype=wp.vec2),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    quantum: float,
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
):
    """Per replica: Σ p_i/d_i² of the fluid particles (fixed point, ``quantum`` k_BT µm³) and their
    count. One block per SUM_CHUNK particles (``wp.launch_tiled``, dim ``sum_blocks(n)``). A frozen
    replica's window stays empty: its controller holds."""
    block, lane = wp.tid()
    add_replica_sums(pressure_terms, particle_type, particle_replica, replica_active, quantum,
                     is_due(step_counter, interval), 2, block, lane, sums)


@wp.kernel
def update_wall_pressure(
    quantum: float,
    replica_active: wp.array(dtype=wp.int32),
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
    wall_pressure_term: wp.array(dtype=float),
):
    """One thread per replica: the walls' p/d² ← the fluid's mean over the window. Clears the sums. A
    frozen replica holds its term (and its window's samples from before the freeze)."""
    r = wp.tid()
    if not is_due(step_counter, interval) or replica_active[r] == 0:
        return
    cnt = sums[r, 1]
    if cnt > wp.int64(0):
        wall_pressure_term[r] = float(sums[r, 0]) * quantum / float(cnt)
    sums[r, 0] = wp.int64(0)
    sums[r, 1] = wp.int64(0)


@wp.kernel
def accumulate_replica_velocity(
    v: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    velocity_quantum: float,
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
):
    """Per replica: Σv_x, Σv_y, Σv_z of fluid particles (fixed point) and their count. One block per
    SUM_CHUNK particles (``wp.launch_tiled``, dim ``sum_blocks(n)``), as ``accumulate_fluid_pressure``."""
    block, lane = wp.tid()
    add_replica_sums(v, particle_type, particle_replica, replica_active, velocity_quantum,
                     is_due(step_counter, interval), 4, block, lane, sums)


@wp.kernel
def update_lateral_force(
    velocity_quantum: float,
    replica_gains: wp.array(dtype=wp.vec2),
    replica_active: wp.array(dtype=wp.int32),
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
    lateral_integral: wp.array(dtype=float),
    mean_velocity: wp.array(dtype=wp.vec3),
    replica_body_force: wp.array(dtype=wp.vec3),
):
    """One thread per replica: PI control of the body force along y that holds the mean fluid velocity
    along y at zero: F_y = I − k_p ⟨u_y⟩ with I ← I − k_i ⟨u_y⟩ per update (replica_gains[r] =
    (k_p, k_i) [k_BT τ/µm²]). Clears the sums. A frozen replica holds its force."""
    r = wp.tid()
    proportional_gain = replica_gains[r][0]
    integral_gain = replica_gains[r][1]
    if not is_due(step_counter, interval) or replica_active[r] == 0:
        return
    cnt = sums[r, 3]
    if cnt > wp.int64(0):
        u = wp.vec3(float(sums[r, 0]), float(sums[r, 1]), float(sums[r, 2])) * (velocity_quantum / float(cnt))
        mean_velocity[r] = u
        lateral_integral[r] = lateral_integral[r] - integral_gain * u[1]
        fb = replica_body_force[r]
        replica_body_force[r] = wp.vec3(fb[0], lateral_integral[r] - proportional_gain * u[1], fb[2])
    for c in range(4):
        sums[r, c] = wp.int64(0)


@wp.kernel
def accumulate_grid(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    box: Box,
    lower: wp.vec3,
    bin_um: wp.vec3,
    dims: wp.vec3i,
    velocity_quantum: float,
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    start: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
):
    """Flow field sampling from step ``start`` on: per grid bin (and replica) Σv (fixed point) and count
    of fluid particles.
    The grid spans lower + [0, dims·bin_um); a position is taken at its periodic image above ``lower``
    along y (so a gap region may extend past Ly); x must lie inside [0, Lx)."""
    i = wp.tid()
    if not is_fluid(particle_type[i]) or not is_due(step_counter, interval) or step_counter[0] < start:
        return
    p = x[i]
    y = lower[1] + (p[1] - lower[1]) - wp.floor((p[1] - lower[1]) / box.lengths[1]) * box.lengths[1]
    ix = int(wp.floor((p[0] - lower[0]) / bin_um[0]))
    iy = int(wp.floor((y - lower[1]) / bin_um[1]))
    iz = int(wp.floor((p[2] - lower[2]) / bin_um[2]))
    if ix < 0 or iy < 0 or iz < 0 or ix >= dims[0] or iy >= dims[1] or iz >= dims[2]:
        return
    b = ((particle_replica[i] * dims[0] + ix) * dims[1] + iy) * dims[2] + iz
    vi = v[i]
    for c in range(3):
        wp.atomic_add(sums, b, c, fixed_point(vi[c], velocity_quantum))
    wp.atomic_add(sums, b, 3, wp.int64(1))


@wp.kernel
def accumulate_layer_volume(
    lower: wp.vec3,
    spacing: float,
    dims: wp.vec3i,
    solids: Solids,
    layer_um: float,
    layers: int,
    # outputs
    counts: wp.array(dtype=wp.int64),
):
    """Volume of each (surface, density layer) by counting the points of a regular grid (one thread per
    point, at the centres of dims cells of size ``spacing`` from ``lower``)."""
    t = wp.tid()
    iz = t % dims[2]
    iy = (t / dims[2]) % dims[1]
    ix = t / (dims[2] * dims[1])
    p = lower + spacing * wp.vec3(float(ix) + 0.5, float(iy) + 0.5, float(iz) + 0.5)
    d, n, s = nearest_surface(p, solids)
    if d >= 0.0 and s >= 0:
        layer = int(d / layer_um)
        if layer < layers:
            wp.atomic_add(counts, s * layers + layer, wp.int64(1))


@wp.func
def interpolation_weight(r: float, radius: float) -> float:
    """Lucy kernel W(r) with support ``radius`` [µm⁻³] (normalisation irrelevant: Shepard weights)."""
    q = r / radius
    if q >= 1.0:
        return 0.0
    return (1.0 + 3.0 * q) * (1.0 - q) * (1.0 - q) * (1.0 - q)


@wp.kernel
def accumulate_interpolated_grid(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    box: Box,
    lower: wp.vec3,
    spacing: wp.vec3,
    dims: wp.vec3i,
    radius: float,
    velocity_quantum: float,
    weight_quantum: float,
    step_counter: wp.array(dtype=wp.int32),
    interval: int,
    start: int,
    # outputs
    sums: wp.array2d(dtype=wp.int64),
):
    """Kernel (Shepard) interpolation of the velocity at the grid points lower + (i + ½) spacing: every
    fluid and wall particle (walls at rest) within ``radius`` of a point adds W v and W (fixed point).
    Point values are insensitive to the frozen packing's count fluctuations, unlike bin averages.
    Positions are taken at their two periodic images above and below ``lower`` along y."""
    i = wp.tid()
    t = particle_type[i]
    if not (is_fluid(t) or t == WALL) or not is_due(step_counter, interval) or step_counter[0] < start:
        return
    p0 = x[i]
    ly = box.lengths[1]
    y_base = lower[1] + (p0[1] - lower[1]) - wp.floor((p0[1] - lower[1]) / ly) * ly
    vi = v[i]
    rep = particle_replica[i]
    for image in range(2):
        p = wp.vec3(p0[0], y_base - float(image) * ly, p0[2])
        lo = wp.vec3i(int(wp.ceil((p[0] - radius - lower[0]) / spacing[0] - 0.5)),
                      int(wp.ceil((p[1] - radius - lower[1]) / spacing[1] - 0.5)),
                      int(wp.ceil((p[2] - radius - lower[2]) / spacing[2] - 0.5)))
        hi = wp.vec3i(int(wp.floor((p[0] + radius - lower[0]) / spacing[0] - 0.5)),
                      int(wp.floor((p[1] + radius - lower[1]) / spacing[1] - 0.5)),
                      int(wp.floor((p[2] + radius - lower[2]) / spacing[2] - 0.5)))
        for ix in range(wp.max(lo[0], 0), wp.min(hi[0], dims[0] - 1) + 1):
            for iy in range(wp.max(lo[1], 0), wp.min(hi[1], dims[1] - 1) + 1):
                for iz in range(wp.max(lo[2], 0), wp.min(hi[2], dims[2] - 1) + 1):
                    g = lower + wp.vec3((float(ix) + 0.5) * spacing[0], (float(iy) + 0.5) * spacing[1],
                                        (float(iz) + 0.5) * spacing[2])
                    w = interpolation_weight(wp.length(p - g), radius)
                    if w > 0.0:
                        b = ((rep * dims[0] + ix) * dims[1] + iy) * dims[2] + iz
                        for c in range(3):
                            wp.atomic_add(sums, b, c, fixed_point(w * vi[c], velocity_quantum * weight_quantum))
                        wp.atomic_add(sums, b, 3, fixed_point(w, weight_quantum))
