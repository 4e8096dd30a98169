"""Counter-based, pair-symmetric Gaussian random numbers.

Three N(0, 1) numbers per pair and step are a pure function of (seed, step, min(id_i, id_j),
max(id_i, id_j)): threads i and j of one pair draw the same numbers without communicating, so the
pair noise is antisymmetric once multiplied by the pair sign, no state is stored, and a run is
reproducible from its seed whatever the thread order. Ids are the persistent ``particle_id`` (not
array slots), so reordering particle arrays by cell does not change the noise.

Hash: Chris Wellons' ``lowbias32`` integer mixer (two multiply-xorshift rounds, a full-avalanche
32-bit permutation), chained over the four keys; normals by Box–Muller on four 24-bit uniforms.
"""
import warp as wp

MIX_1 = wp.constant(wp.uint32(0x7FEB352D))
MIX_2 = wp.constant(wp.uint32(0x846CA68B))
GOLDEN = wp.constant(wp.uint32(0x9E3779B9))
STREAM_2 = wp.constant(wp.uint32(0x632BE5AB))
STREAM_3 = wp.constant(wp.uint32(0x85157AF5))
STREAM_4 = wp.constant(wp.uint32(0x2545F491))
SHIFT_8 = wp.constant(wp.uint32(8))
SHIFT_15 = wp.constant(wp.uint32(15))
SHIFT_16 = wp.constant(wp.uint32(16))


@wp.func
def lowbias32(x: wp.uint32) -> wp.uint32:
    x = x ^ (x >> SHIFT_16)
    x = x * MIX_1
    x = x ^ (x >> SHIFT_15)
    x = x * MIX_2
    x = x ^ (x >> SHIFT_16)
    return x


@wp.func
def uniform_open(h: wp.uint32) -> float:
    """Uniform in (0, 1) from the top 24 bits (never 0, so log() is finite)."""
    return (float(h >> SHIFT_8) + 0.5) * (1.0 / 16777216.0)


@wp.func
def step_key(seed: wp.uint32, step: int) -> wp.uint32:
    """Per-step key, computed once per thread (not per pair)."""
    return lowbias32(seed ^ lowbias32(wp.uint32(step) + GOLDEN))


@wp.func
def pair_normals(key: wp.uint32, id_i: int, id_j: int) -> wp.vec3:
    """Three N(0,1) numbers, identical for (i, j) and (j, i)."""
    a = wp.uint32(wp.min(id_i, id_j))
    b = wp.uint32(wp.max(id_i, id_j))
    h = lowbias32(lowbias32(key ^ a) + b)
    u1 = uniform_open(h)
    u2 = uniform_open(lowbias32(h + STREAM_2))
    u3 = uniform_open(lowbias32(h + STREAM_3))
    u4 = uniform_open(lowbias32(h + STREAM_4))
    r1 = wp.sqrt(-2.0 * wp.log(u1))
    r2 = wp.sqrt(-2.0 * wp.log(u3))
    t1 = 2.0 * wp.pi * u2
    return wp.vec3(r1 * wp.cos(t1), r1 * wp.sin(t1), r2 * wp.cos(2.0 * wp.pi * u4))


@wp.func
def signed_pair_normals(key: wp.uint32, id_i: int, id_j: int) -> wp.vec3:
    """pair_normals times the pair sign σ_ij (+1 if id_i < id_j, else −1): seen from j it is the
    negative of what i sees, so a force built on it is antisymmetric, F_ji = −F_ij."""
    xi = pair_normals(key, id_i, id_j)
    if id_i > id_j:
        xi = -xi
    return xi


@wp.kernel
def draw_pair_normals(seed: wp.uint32, step: int, id_i: wp.array(dtype=wp.int32),
                      id_j: wp.array(dtype=wp.int32),
                      # outputs
                      out: wp.array(dtype=wp.vec3)):
    """out[k] = pair_normals for the pair (id_i[k], id_j[k]) at ``step`` (for statistics tests)."""
    k = wp.tid()
    out[k] = pair_normals(step_key(seed, step), id_i[k], id_j[k])
