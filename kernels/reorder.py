"""Permutation of per-particle arrays into cell order (gather: dst[k] = src[order[k]], then copied back
by kernels, not memcpy: the reordering runs inside conditional graph nodes)."""
import warp as wp


@wp.kernel
def flagged_order(members: wp.array(dtype=wp.int32), particle_replica: wp.array(dtype=wp.int32),
                  replica_flag: wp.array(dtype=wp.int32),
                  # outputs
                  order: wp.array(dtype=wp.int32)):
    """order[k] = members[k] where slot k's replica is flagged for a rebuild, else k (unmoved). The
    cell order is replica-major and each replica's particles fill one fixed block of slots, so slot k
    and members[k] belong to the same replica, and a replica not flagged keeps its order."""
    k = wp.tid()
    if replica_flag[particle_replica[k]] != 0:
        order[k] = members[k]
    else:
        order[k] = k


@wp.kernel
def gather_vec3(src: wp.array(dtype=wp.vec3), order: wp.array(dtype=wp.int32),
                # outputs
                dst: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_float(src: wp.array(dtype=float), order: wp.array(dtype=wp.int32),
                 # outputs
                 dst: wp.array(dtype=float)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_int(src: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32),
               # outputs
               dst: wp.array(dtype=wp.int32)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def copy_vec3(src: wp.array(dtype=wp.vec3),
              # outputs
              dst: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    dst[k] = src[k]


@wp.kernel
def copy_float(src: wp.array(dtype=float),
               # outputs
               dst: wp.array(dtype=float)):
    k = wp.tid()
    dst[k] = src[k]


@wp.kernel
def copy_int(src: wp.array(dtype=wp.int32),
             # outputs
             dst: wp.array(dtype=wp.int32)):
    k = wp.tid()
    dst[k] = src[k]


@wp.kernel
def advance_counter(counter: wp.array(dtype=wp.int32)):
    counter[0] = counter[0] + 1
