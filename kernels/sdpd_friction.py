"""Split pair friction: the friction + noise of SDPD integrated implicitly (midpoint rule) over a step.

The pair friction of ``sdpd_forces`` is linear in the generalised velocities q = (v, ω): with positions
fixed, M dq/dt = −Γ q + noise, Γ symmetric positive semi-definite (the dissipation Σ_pairs w u·C u,
u = v_ij + ½ r_ij × (ω_i + ω_j)), noise of covariance 2 k_BT Γ. Velocity Verlet (DPD-VV) treats it
explicitly: stable only while dt μ_max(M⁻¹Γ) < 2, and its half-step velocities, which move the particles,
carry k_BT/(1 − μ dt/2) in mode μ. The midpoint rule

    (M + ½ dt Γ) Δq = −dt Γ q + √(2 k_BT dt) G_noise ξ        (q ← q + Δq)

keeps k_BT exactly in every mode for any dt (stationary variance of a linear OU process, reference
§10), so it has no friction Courant limit. The right-hand side is dt × the friction + noise force of
the split force pass (``force_kernel(..., split_friction=True)``); the system is solved by K steps of
Chebyshev iteration on I + L, L = ½ dt M⁻¹Γ, spectrum in [1, 1 + ℓ] with ℓ = ½ dt μ_max. Each step
applies Γ once: ``pair_friction_of_field``, a gather pass like the force pass (no noise, no pressure).
Every iterate is a sum of pair-antisymmetric impulses (F_ij = −F_ji, with the pair torques of spin
SDPD), so linear and angular momentum are conserved exactly, whatever K. WALL particles stay at rest
(Δq = 0), membrane vertices are not part of the solve (their coupling stays explicit in the force pass).
"""
import warp as wp

from .neighbours import Box, box_displacement
from .particle_types import WALL
from .sdpd_forces import SDPDCoefficients
from .sdpd_smoothing import smoothing_f


@wp.kernel
def pair_friction_of_field(
    x: wp.array(dtype=wp.vec3),
    dv: wp.array(dtype=wp.vec3),
    dw: wp.array(dtype=wp.vec3),
    pressure_terms: wp.array(dtype=wp.vec2),
    particle_replica: wp.array(dtype=wp.int32),
    replica_contrast: wp.array(dtype=wp.vec4),
    box: Box,
    coeff: SDPDCoefficients,
    membrane_first: int,
    index: wp.array2d(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
    # outputs
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
):
    """f = −(Γ q)_v [k_BT/µm] and torque = −(Γ q)_ω [k_BT]: the SDPD friction force and torque that the
    velocity/spin field q = (dv, dw) [µm/τ, 1/τ] would feel (the force pass's F^D, same pair scales:
    replica_contrast[r] of i's replica r, ``sdpd_forces.contrast_row``)."""
    i = wp.tid()
    if i >= membrane_first:
        f[i] = wp.vec3()
        torque[i] = wp.vec3()
        return
    xi = x[i]
    vi = dv[i]
    wi = dw[i]
    pti = pressure_terms[i]
    inner_i = pti[1] < 0.0
    inv_di = wp.abs(pti[1])
    inner_scale = replica_contrast[particle_replica[i]][0]  # s of i's replica (pairs never cross replicas)
    h2 = coeff.h * coeff.h
    fi = wp.vec3()
    ti = wp.vec3()
    for k in range(count[i]):
        j = index[k, i]
        rij = box_displacement(xi - x[j], box)
        r2 = wp.length_sq(rij)
        if r2 >= h2:
            continue
        r = wp.sqrt(r2)
        e = rij / r
        ptj = pressure_terms[j]
        w = smoothing_f(coeff.kind, r, coeff.h) * inv_di * wp.abs(ptj[1])
        vij = vi - dv[j]
        u = vij + (0.5 * coeff.spin_coupling) * wp.cross(rij, wi + dw[j])
        friction = float(1.0)
        if inner_i and ptj[1] < 0.0:
            friction = inner_scale
        f_diss = -(friction * coeff.friction_a * w) * u - (friction * coeff.friction_b * w * wp.dot(e, vij)) * e
        fi += f_diss
        ti += wp.cross(rij, f_diss)
    f[i] = fi
    torque[i] = (-0.5 * coeff.spin_coupling) * ti


@wp.func
def solved(i: int, particle_type: wp.array(dtype=wp.int32), membrane_first: int) -> bool:
    """Particle i takes part in the friction update (fluid: not a wall, not a membrane vertex)."""
    return i < membrane_first and particle_type[i] != WALL


@wp.kernel
def friction_start(
    particle_type: wp.array(dtype=wp.int32),
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    membrane_first: int,
    f_fric: wp.array(dtype=wp.vec3),
    torque_fric: wp.array(dtype=wp.vec3),
    dt: float,
    inv_theta: float,
    # outputs
    v: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    res_v: wp.array(dtype=wp.vec3),
    res_w: wp.array(dtype=wp.vec3),
    dir_v: wp.array(dtype=wp.vec3),
    dir_w: wp.array(dtype=wp.vec3),
):
    """Residual r₀ = M⁻¹ dt (F^D + F^R) (the explicit step), first Chebyshev step d₀ = r₀/θ, q += d₀."""
    i = wp.tid()
    if not solved(i, particle_type, membrane_first):
        res_v[i] = wp.vec3()
        res_w[i] = wp.vec3()
        dir_v[i] = wp.vec3()
        dir_w[i] = wp.vec3()
        return
    rv = (dt / particle_mass[i]) * f_fric[i]
    rw = (dt / particle_inertia[i]) * torque_fric[i]
    res_v[i] = rv
    res_w[i] = rw
    dir_v[i] = inv_theta * rv
    dir_w[i] = inv_theta * rw
    v[i] = v[i] + inv_theta * rv
    omega[i] = omega[i] + inv_theta * rw


@wp.kernel
def friction_iterate(
    particle_type: wp.array(dtype=wp.int32),
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    membrane_first: int,
    f_dir: wp.array(dtype=wp.vec3),
    torque_dir: wp.array(dtype=wp.vec3),
    half_dt: float,
    c_dir: float,
    c_res: float,
    # outputs
    v: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    res_v: wp.array(dtype=wp.vec3),
    res_w: wp.array(dtype=wp.vec3),
    dir_v: wp.array(dtype=wp.vec3),
    dir_w: wp.array(dtype=wp.vec3),
):
    """One Chebyshev step: r −= (I + L) d with L d = −½dt M⁻¹ (f_dir, torque_dir) (the friction of the
    field d), d ← c_dir d + c_res r, q += d."""
    i = wp.tid()
    if not solved(i, particle_type, membrane_first):
        return
    rv = res_v[i] - dir_v[i] + (half_dt / particle_mass[i]) * f_dir[i]
    rw = res_w[i] - dir_w[i] + (half_dt / particle_inertia[i]) * torque_dir[i]
    dv = c_dir * dir_v[i] + c_res * rv
    dw = c_dir * dir_w[i] + c_res * rw
    res_v[i] = rv
    res_w[i] = rw
    dir_v[i] = dv
    dir_w[i] = dw
    v[i] = v[i] + dv
    omega[i] = omega[i] + dw
