"""SDPD pair forces and torques in one gather pass over the Verlet list.

Español & Revenga (PRE 67, 026705 (2003)) with the angular-momentum extension of Müller, Fedosov &
Gompper (J. Comput. Phys. 281, 301 (2015)); formulas of reference §1.2 and §1.5. For a pair with
r_ij = x_i − x_j (minimum image), e = r_ij/r, v_ij = v_i − v_j, F_ij = F(r), w_ij = F_ij/(d_i d_j):

- conservative  F^C = (p_i/d_i² + p_j/d_j²) F_ij r_ij
- dissipative   F^D = −A w_ij [v_ij + s ½ r_ij × (ω_i + ω_j)] − B w_ij e (e·v_ij)
- random        F^R = σ_ij [√(2k_BT A/dt) ξ + (√(2k_BT (A+B)/dt) − √(2k_BT A/dt)) e (e·ξ)] √w_ij
- torque        N_i += −s ½ r_ij × (F^D + F^R)

so ⟨F^R F^R⟩dt = 2k_BT [A w (1 − ee) + (A+B) w ee], the fluctuation–dissipation partner of F^D.
s = 1 (spin on): A = 20η/3 − 4ζ, B = 10ζ − 20η/3, rotational viscosity A/4. s = 0 is plain
Español–Revenga SDPD: A = 5η/3 − ζ, B = 5(ζ + η/3), no torques. ξ are the pair-symmetric normals of
``pair_random`` keyed on particle ids, σ_ij = +1 if id_i < id_j else −1: F_ji = −F_ij exactly, and
r_ij × F_ij + N_ij + N_ji = 0 pair by pair, so one pass conserves linear and angular momentum.

Viscosity contrast C, per replica: a pair of two FLUID_INNER particles has s A, s B and √s the noise
amplitudes (s, the friction factor that realises C η: ``SDPDParams.inner_friction_scale``); a cytosol
particle's coupling to the membrane has C γ and √C. ``replica_contrast[r]`` = (s, √s, C, √C) of replica
r (``contrast_row``; a pair never crosses replicas, so i's replica decides), read once per thread. The
density pass marks inner particles by a negative 1/d in their pressure terms, so the force pass tells
them apart from the one 8-byte load it makes anyway.

Thread i writes only f[i] and torque[i] (pairs are stored from both sides; no atomics); after the
force pass ``Simulation`` launches the fluid–membrane coupling: ``fluid_membrane_forces`` adds the
fluid side to f[i] (rows with membrane entries only), and a membrane vertex's f comes from
``membrane_pair_forces`` (one thread per entry of its list, each pair's force into a scratch column)
and ``sum_membrane_pair_forces`` (the column summed in list order).
Walls (v = 0, ω = 0, d = d0) enter as ordinary neighbours; they get no list, so their f is 0.
Membrane vertices are the particles from ``membrane_first`` on (a contiguous tail the cell reordering
leaves in place, so one index compare, no type load, tells them apart): a fluid particle's list
holds them in the back part of its row, which the force pass does not read (``build_verlet_list``);
fluid–membrane pairs get the dissipative coupling of ``membrane_coupling`` instead of SDPD from
``fluid_membrane_forces`` (the fluid side, added to f after the pass) and ``membrane_pair_forces``
(the vertex side); membrane–membrane and membrane–wall pairs get nothing here (the membrane's own
forces are the ``membrane_*`` terms).

Specialisation (``sdpd_kernels``): the membrane branch (vertex threads) and the
contrast branch (inner–inner pair scale) are compiled in or out by ``wp.static`` flags of a kernel
factory; ``eval_sdpd_forces`` is the generic kernel (both in). A kernel without them computes the same
bits as the generic one for a scene without cells (tested): every removed branch is one that such a scene
never takes, and the scale 1 it leaves is an exact multiplication.

Split friction (``split_friction=True``, ``fluid.FRICTION_SCHEMES``): f gets only the conservative (and
fluid–membrane) forces, torque 0, and the friction + noise force and torque of the half-step velocities
go to ``f_fric``, ``torque_fric`` for the pair-friction update of ``sdpd_friction``.
"""
import functools
import math

import warp as wp

from .membrane_coupling import CouplingCoefficients, coupling_force
from .neighbours import Box, box_displacement, replica_box
from .pair_random import signed_pair_normals, step_key
from .sdpd_density import density_kernel
from .particle_types import is_fluid
from .sdpd_smoothing import smoothing_f


@wp.struct
class SDPDCoefficients:
    """Per-run constants of the force pass (sim units: µm, k_BT, τ)."""

    kind: int  # smoothing function (sdpd_smoothing.KERNEL_KINDS)
    h: float  # cutoff [µm]
    friction_a: float  # A [k_BT τ/µm³]
    friction_b: float  # B [k_BT τ/µm³]
    spin_coupling: float  # 1: SDPD with spin, 0: plain SDPD
    noise_a: float  # √(2 k_BT A / dt)
    noise_ab: float  # √(2 k_BT (A+B) / dt)
    seed: wp.uint32


def contrast_row(params) -> tuple[float, float, float, float]:
    """(s, √s, C, √C) of a fluid with contrast C = ``params.inner_viscosity_ratio``: one row of the
    ``replica_contrast`` array (vec4 [replicas]) the force pass and the split friction read; s
    (``SDPDParams.inner_friction_scale``) scales inner–inner pair friction, C the cytosol's coupling to
    the membrane (purely dissipative)."""
    s, c = params.inner_friction_scale, params.inner_viscosity_ratio
    return (s, math.sqrt(s), c, math.sqrt(c))


@wp.func
def fluid_membrane_force(key: wp.uint32, id_i: int, id_j: int, rij: wp.vec3, vij: wp.vec3, cytosol: bool,
                         contrast: wp.vec4, coupling: CouplingCoefficients) -> wp.vec3:
    """Coupling force [k_BT/µm] on i of a fluid–membrane pair (either side); ``cytosol``: the fluid
    particle is cytosol, whose side of the membrane has the inner viscosity (C γ, √C noise; ``contrast``
    is the replica's ``contrast_row``)."""
    friction = float(1.0)
    noise = float(1.0)
    if cytosol:
        friction = contrast[2]
        noise = contrast[3]
    return coupling_force(rij, vij, signed_pair_normals(key, id_i, id_j), coupling, friction, noise)



def _pair_sum(has_contrast: bool, split_friction: bool):
    """wp.func: the sums over fluid particle i's list, (conservative [+ friction, noise] force,
    friction + noise force, Σ r × (friction + noise)); with ``split_friction`` False the second is 0
    and the first holds all (the generic kernel's accumulation order)."""

    @wp.func
    def pair_sum(i: int, x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), omega: wp.array(dtype=wp.vec3),
                 particle_id: wp.array(dtype=wp.int32), pressure_terms: wp.array(dtype=wp.vec2), box: Box,
                 coeff: SDPDCoefficients, contrast: wp.vec4, key: wp.uint32, index: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
        xi = x[i]
        vi = v[i]
        id_i = particle_id[i]
        wi = omega[i]
        pti = pressure_terms[i]
        inner_i = pti[1] < 0.0
        inv_di = wp.abs(pti[1])
        h2 = coeff.h * coeff.h
        fi = wp.vec3()
        fr = wp.vec3()
        ti = wp.vec3()
        for k in range(count[i]):
            j = index[k, i]
            rij = box_displacement(xi - x[j], box)  # j: fluid or wall (the coupling: fluid_membrane_forces)
            r2 = wp.length_sq(rij)
            if r2 >= h2:
                continue
            r = wp.sqrt(r2)
            e = rij / r
            fw = smoothing_f(coeff.kind, r, coeff.h)
            ptj = pressure_terms[j]
            w = fw * inv_di * wp.abs(ptj[1])
            vij = vi - v[j]
            u = vij + (0.5 * coeff.spin_coupling) * wp.cross(rij, wi + omega[j])
            friction = float(1.0)
            noise = float(1.0)
            if wp.static(has_contrast):
                if inner_i and ptj[1] < 0.0:
                    friction = contrast[0]
                    noise = contrast[1]
            f_diss = -(friction * coeff.friction_a * w) * u - (friction * coeff.friction_b * w * wp.dot(e, vij)) * e
            xi_ij = signed_pair_normals(key, id_i, particle_id[j])
            f_rand = (noise * wp.sqrt(w)) * (coeff.noise_a * xi_ij + ((coeff.noise_ab - coeff.noise_a) * wp.dot(e, xi_ij)) * e)
            if wp.static(split_friction):
                fi += ((pti[0] + ptj[0]) * fw) * rij
                fr += f_diss + f_rand
            else:
                fi += ((pti[0] + ptj[0]) * fw) * rij + f_diss + f_rand
            ti += wp.cross(rij, f_diss + f_rand)
        return fi, fr, ti

    return pair_sum


@wp.kernel
def fluid_membrane_forces(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_id: wp.array(dtype=wp.int32),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_seed: wp.array(dtype=wp.uint32),
    replica_active: wp.array(dtype=wp.int32),
    replica_contrast: wp.array(dtype=wp.vec4),
    pressure_terms: wp.array(dtype=wp.vec2),
    box: Box,
    membrane_first: int,
    coupling: CouplingCoefficients,
    step_counter: wp.array(dtype=wp.int32),
    index: wp.array2d(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
    membrane_entries: wp.array(dtype=wp.int32),
    coupled_rows: wp.array(dtype=wp.int32),
    coupled_start: wp.array(dtype=wp.int32),
    # outputs
    f: wp.array(dtype=wp.vec3),
):
    """f[i] += the coupling forces [k_BT/µm] on fluid particle i = coupled_rows[t] (thread t, over the
    compacted rows with a back part; launch ≥ their count, e.g. membrane_first) from the membrane vertices of its row, ``index[capacity - 1 - q, i]`` for q < ``membrane_entries[i]`` (the
    row's back part, ``neighbours.build_verlet_list``), after the force pass, which reads only the
    front part. A separate launch keeps the force pass at the register count and occupancy of a scene
    without cells (session 25's probe: the coupling branch inside its pair loop cost a third of the
    pass), and the back part lets it read only the vertices (session 26: looping over whole rows to
    find them cost 0.16 ms, half the force pass). The vertex side of each pair is
    ``membrane_pair_forces``: the same pair-symmetric numbers, F_vertex = −F_fluid."""
    t = wp.tid()
    if t >= coupled_start[coupled_start.shape[0] - 1]:
        return
    i = coupled_rows[t]  # thread t: the t-th row with a back part (``VerletList._compact_coupled_rows``)
    rep = particle_replica[i]
    if replica_active[rep] == 0 or not is_fluid(particle_type[i]):
        return
    key = step_key(replica_seed[rep], step_counter[0])
    box_r = replica_box(box, rep)
    xi = x[i]
    vi = v[i]
    id_i = particle_id[i]
    inner_i = pressure_terms[i][1] < 0.0
    contrast = replica_contrast[rep]
    fi = wp.vec3()
    last = index.shape[0] - 1
    for q in range(membrane_entries[i]):
        j = index[last - q, i]
        fi += fluid_membrane_force(key, id_i, particle_id[j], box_displacement(xi - x[j], box_r), vi - v[j],
                                   inner_i, contrast, coupling)
    f[i] = f[i] + fi


@wp.kernel
def membrane_pair_forces(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    particle_id: wp.array(dtype=wp.int32),
    particle_type: wp.array(dtype=wp.int32),
    particle_replica: wp.array(dtype=wp.int32),
    replica_seed: wp.array(dtype=wp.uint32),
    replica_active: wp.array(dtype=wp.int32),
    replica_contrast: wp.array(dtype=wp.vec4),
    pressure_terms: wp.array(dtype=wp.vec2),
    box: Box,
    membrane_first: int,
    coupling: CouplingCoefficients,
    step_counter: wp.array(dtype=wp.int32),
    index: wp.array2d(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
    # outputs
    pair_force: wp.array2d(dtype=wp.vec3),
):
    """Thread (q, m): the coupling force [k_BT/µm] on membrane vertex i = membrane_first + m from the
    q-th entry of its list, into ``pair_force[q, m]`` (exactly 0 for an entry that is no fluid
    particle, or past the list's end). One thread per pair instead of one per vertex: a vertex lists
    ~100 fluid neighbours, and the force pass's vertex threads, each looping over them, were its
    slowest warps (session 24's profile: the pass cost 2.1× the cell-free one)."""
    q, m = wp.tid()
    i = membrane_first + m
    rep = particle_replica[i]
    if replica_active[rep] == 0:  # a frozen replica: its forces are not used
        return
    f = wp.vec3()
    if q < count[i]:
        j = index[q, i]
        if is_fluid(particle_type[j]):
            f = fluid_membrane_force(step_key(replica_seed[rep], step_counter[0]), particle_id[i], particle_id[j],
                                     box_displacement(x[i] - x[j], replica_box(box, rep)), v[i] - v[j],
                                     pressure_terms[j][1] < 0.0, replica_contrast[rep], coupling)
    pair_force[q, m] = f


@wp.kernel
def sum_membrane_pair_forces(
    particle_replica: wp.array(dtype=wp.int32),
    replica_active: wp.array(dtype=wp.int32),
    membrane_first: int,
    count: wp.array(dtype=wp.int32),
    pair_force: wp.array2d(dtype=wp.vec3),
    # outputs
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
):
    """f [k_BT/µm] of membrane vertex membrane_first + m: its ``pair_force`` column summed in list
    order (the order of the former per-vertex loop; the zeros of skipped entries add nothing), torque 0:
    the membrane's own forces are the ``membrane_*`` terms."""
    m = wp.tid()
    i = membrane_first + m
    if replica_active[particle_replica[i]] == 0:
        return
    fm = wp.vec3()
    for q in range(count[i]):
        fm += pair_force[q, m]
    f[i] = fm
    torque[i] = wp.vec3()


@functools.lru_cache(maxsize=None)
def force_kernel(has_membrane: bool = True, has_contrast: bool = True, split_friction: bool = False):
    """The force pass, specialised: ``has_membrane`` False compiles out the skip of membrane vertex
    threads (the scene has no cell: membrane_first = particle count), ``has_contrast`` False
    the inner–inner friction scale (no FLUID_INNER particle). ``split_friction``: the kernel takes two
    more outputs, ``f_fric`` [k_BT/µm] and ``torque_fric`` [k_BT], the friction + noise part (f then
    holds the conservative and coupling forces, torque 0)."""
    pair_sum = _pair_sum(bool(has_contrast), bool(split_friction))

    if split_friction:
        @wp.kernel(module="unique")
        def eval_sdpd_forces_split(
            x: wp.array(dtype=wp.vec3),
            v: wp.array(dtype=wp.vec3),
            omega: wp.array(dtype=wp.vec3),
            particle_id: wp.array(dtype=wp.int32),
            particle_type: wp.array(dtype=wp.int32),
            particle_replica: wp.array(dtype=wp.int32),
            replica_seed: wp.array(dtype=wp.uint32),
            replica_active: wp.array(dtype=wp.int32),
            replica_contrast: wp.array(dtype=wp.vec4),
            pressure_terms: wp.array(dtype=wp.vec2),
            box: Box,
            coeff: SDPDCoefficients,
            membrane_first: int,
            step_counter: wp.array(dtype=wp.int32),
            index: wp.array2d(dtype=wp.int32),
            count: wp.array(dtype=wp.int32),
            # outputs
            f: wp.array(dtype=wp.vec3),
            torque: wp.array(dtype=wp.vec3),
            f_fric: wp.array(dtype=wp.vec3),
            torque_fric: wp.array(dtype=wp.vec3),
        ):
            i = wp.tid()
            rep = particle_replica[i]
            if replica_active[rep] == 0:
                return
            key = step_key(replica_seed[rep], step_counter[0])
            box = replica_box(box, rep)
            if wp.static(has_membrane):
                if i >= membrane_first:  # f, torque from membrane_pair_forces (f_fric, torque_fric 0)
                    f_fric[i] = wp.vec3()
                    torque_fric[i] = wp.vec3()
                    return
            torque[i] = wp.vec3()
            fi, fr, ti = pair_sum(i, x, v, omega, particle_id, pressure_terms, box, coeff, replica_contrast[rep],
                                  key, index, count)
            f[i] = fi
            f_fric[i] = fr
            torque_fric[i] = (-0.5 * coeff.spin_coupling) * ti

        return eval_sdpd_forces_split

    @wp.kernel(module="unique")
    def eval_sdpd_forces(
        x: wp.array(dtype=wp.vec3),
        v: wp.array(dtype=wp.vec3),
        omega: wp.array(dtype=wp.vec3),
        particle_id: wp.array(dtype=wp.int32),
        particle_type: wp.array(dtype=wp.int32),
        particle_replica: wp.array(dtype=wp.int32),
        replica_seed: wp.array(dtype=wp.uint32),
        replica_active: wp.array(dtype=wp.int32),
        replica_contrast: wp.array(dtype=wp.vec4),
        pressure_terms: wp.array(dtype=wp.vec2),
        box: Box,
        coeff: SDPDCoefficients,
        membrane_first: int,
        step_counter: wp.array(dtype=wp.int32),
        index: wp.array2d(dtype=wp.int32),
        count: wp.array(dtype=wp.int32),
        # outputs
        f: wp.array(dtype=wp.vec3),
        torque: wp.array(dtype=wp.vec3),
    ):
        """f[i] [k_BT/µm] and torque[i] [k_BT] from all pairs within the cutoff (overwritten).
        Particles i >= membrane_first are membrane vertices (membrane_first = particle count: none),
        skipped here: ``membrane_pair_forces`` and ``sum_membrane_pair_forces`` write their f, torque.
        The pair noise of particle i's replica r is keyed on replica_seed[r] (uint32 [replicas]) and
        replica-local particle ids, so a replica of a batch draws its run alone's numbers;
        replica_contrast[r] (vec4 [replicas], ``contrast_row``) holds its viscosity contrast."""
        i = wp.tid()
        rep = particle_replica[i]
        if replica_active[rep] == 0:  # a frozen replica (``warpdld.batch``): its forces are not used
            return
        key = step_key(replica_seed[rep], step_counter[0])
        box = replica_box(box, rep)
        if wp.static(has_membrane):
            if i >= membrane_first:  # f, torque from membrane_pair_forces and sum_membrane_pair_forces
                return
        fi, fr, ti = pair_sum(i, x, v, omega, particle_id, pressure_terms, box, coeff, replica_contrast[rep],
                              key, index, count)
        f[i] = fi
        torque[i] = (-0.5 * coeff.spin_coupling) * ti

    return eval_sdpd_forces


#: the generic force pass (membrane and contrast branches compiled in), the velocity-Verlet form
eval_sdpd_forces = force_kernel(True, True, False)


def sdpd_kernels(has_membrane: bool, has_contrast: bool, split_friction: bool = False):
    """(density kernel, force kernel) for a scene: ``has_membrane`` = the scene has cells (membrane
    vertices in the particle arrays), ``has_contrast`` = it has FLUID_INNER particles with
    inner_viscosity_ratio ≠ 1; ``split_friction`` = ``SDPDParams.friction_scheme`` is a split scheme.
    Launch arguments are those of ``compute_density`` and ``eval_sdpd_forces`` (the split force
    kernel takes ``f_fric``, ``torque_fric`` after ``torque``). Kernels are built once per flag set."""
    return density_kernel(has_membrane, has_contrast), force_kernel(has_membrane, has_contrast, split_friction)
