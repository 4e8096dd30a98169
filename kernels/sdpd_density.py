"""SDPD number density and equation of state (Español & Revenga, PRE 67, 026705 (2003)).

Convention: the density includes the self term, d_i = W(0) + Σ_{j≠i} W(r_ij) [µm⁻³] (as in
Español & Revenga); the EOS is p(d) = p0 (d/d0)^α − b [k_BT/µm³], so c² = α p0 / (m d0).
Frozen WALL particles have no neighbour list: they are given d = d0 and the pressure term p/d² of
``wall_pressure_term`` per replica: p(d0)/d0² by default (0 for the default b = p0), or the fluid's
mean p_i/d_i² with ``WallSettings.match_wall_pressure`` (kept by ``warpdld.walls``). The EOS is convex,
so the fluid's mean pressure term lies above p(d̄)/d̄²: a wall at p(d0) pushes back less than the fluid
it stands for, and the fluid piles up against it.

``density_kernel(has_membrane, has_contrast)`` compiles the membrane-vertex and FLUID_INNER branches
in or out (``wp.static``); ``compute_density`` is the generic kernel (both in), bitwise equal to the
specialised ones where those branches are not taken.
"""
import functools

import warp as wp

from .neighbours import Box, box_displacement, replica_box
from .particle_types import FLUID_INNER, WALL
from .sdpd_smoothing import smoothing_w


@wp.func
def eos_pressure(d: float, d0: float, p0: float, alpha: float, b: float) -> float:
    """p = p0 (d/d0)^α − b [k_BT/µm³]."""
    return p0 * wp.pow(d / d0, alpha) - b


@functools.lru_cache(maxsize=None)
def density_kernel(has_membrane: bool = True, has_contrast: bool = True):
    """The density pass; ``has_membrane`` False: no membrane vertices (membrane_first = particle
    count), ``has_contrast`` False: no FLUID_INNER marker (no inner pair scale to select; only valid
    where the cytosol, if any, has C = 1)."""

    @wp.kernel(module="unique")
    def compute_density(
        x: wp.array(dtype=wp.vec3),
        particle_type: wp.array(dtype=wp.int32),
        particle_replica: wp.array(dtype=wp.int32),
        replica_active: wp.array(dtype=wp.int32),
        wall_pressure_term: wp.array(dtype=float),
        box: Box,
        membrane_first: int,
        kind: int,
        h: float,
        replica_density_ref: wp.array(dtype=float),
        p0: float,
        alpha: float,
        b: float,
        index: wp.array2d(dtype=wp.int32),
        count: wp.array(dtype=wp.int32),
        # outputs
        density: wp.array(dtype=float),
        pressure_terms: wp.array(dtype=wp.vec2),
    ):
        """density[i] = d_i [µm⁻³]; pressure_terms[i] = (p_i/d_i² [k_BT µm³], ±1/d_i [µm³]), the two
        per-particle factors the force pass reads for every neighbour (one 8-byte load); the sign of
        the second is − for FLUID_INNER (the force pass's viscosity-contrast marker, |·| is 1/d).
        wall_pressure_term [k_BT µm³], per replica: the p/d² that WALL particles carry.
        replica_density_ref [µm⁻³], per replica: the EOS reference d0 (each replica's fluid is
        calibrated to its own equilibrated block, ``builder.calibrated_parameters``).
        Membrane vertices (i >= membrane_first) are no fluid volume: they neither count in a fluid
        particle's density nor have one (d0, pressure term 0; the force pass does not read it)."""
        i = wp.tid()
        if replica_active[particle_replica[i]] == 0:  # a frozen replica: nothing moves, nothing to update
            return
        d0 = replica_density_ref[particle_replica[i]]  # the EOS reference of i's replica [µm⁻³]
        if wp.static(has_membrane):
            if i >= membrane_first:
                density[i] = d0
                pressure_terms[i] = wp.vec2(0.0, 1.0 / d0)
                return
        xi = x[i]
        box = replica_box(box, particle_replica[i])
        d = smoothing_w(kind, 0.0, h)
        h2 = h * h
        for k in range(count[i]):
            j = index[k, i]  # fluid and walls only: the row's vertices are past count[i]
            r2 = wp.length_sq(box_displacement(xi - x[j], box))
            if r2 < h2:
                d += smoothing_w(kind, wp.sqrt(r2), h)
        if particle_type[i] == WALL:
            density[i] = d0
            pressure_terms[i] = wp.vec2(wall_pressure_term[particle_replica[i]], 1.0 / d0)
            return
        density[i] = d
        inv_d = 1.0 / d
        marked = inv_d
        if wp.static(has_contrast):
            if particle_type[i] == FLUID_INNER:  # the force pass reads the sign: inner–inner pairs have C η
                marked = -inv_d
        pressure_terms[i] = wp.vec2(eos_pressure(d, d0, p0, alpha, b) * inv_d * inv_d, marked)

    return compute_density


#: the generic density pass (membrane and contrast branches compiled in)
compute_density = density_kernel(True, True)
