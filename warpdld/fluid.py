"""SDPD fluid parameters: the frozen set the kernels use, and the chooser from physical inputs.

Simulation units (``warpdld.units``): length µm, energy k_BT = 1, time τ fixed by matching the
physical viscosity to ``eta`` below; mass is derived (k_BT τ²/µm²).

The dissipative coefficients follow reference §1.5: with spin (Müller, Fedosov & Gompper 2015)
A = 20η/3 − 4ζ, B = 10ζ − 20η/3 (rotational viscosity η_r = A/4, spins relax to ½∇×v in
τ_ω = n I / A); plain Español–Revenga SDPD has A = 5η/3 − ζ, B = 5(ζ + η/3). Positive friction needs
0 < ζ ≤ 5η/3; the default ζ = 2η/3 gives B = 0.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from warpdld.errors import InputError
from warpdld.kernels.sdpd_forces import SDPDCoefficients
from warpdld.kernels.sdpd_smoothing import KERNEL_KINDS, smoothing_f_integral
from warpdld.scene import CYTOSOL_MASS_MODES
from warpdld.units import K_B, UnitSystem

#: friction_rate · dt of the default time step (DPD-VV). Measured on quick CPU boxes (docs/fluid.md,
#: "Time step"): T_trans, T_rot within 0.5 % of k_BT up to 2.0; the reverse-Poiseuille viscosity and the
#: spin flat from 0.4 to 1.6, broken at 2.0 (η +13 % on the 1.2–1.6 runs, spin 1.15: the explicit friction's
#: stability edge is 2/(μ_max/friction_rate) = 2.07). 1.5 keeps a margin below the last good value.
FRICTION_COURANT = 1.5
#: (friction_rate + the added explicit friction) · dt next to a membrane (``SDPDParams.with_added_friction``):
#: the sum of the fluid's and the coupling's friction rates. Measured on the quick cell-in-fluid box
#: (docs/fluid.md, "Time step"): membrane temperature 1.010 (sum 1.5), 1.011 ± 0.002 (1.8), 1.013 ± 0.002
#: (1.85), 1.017 ± 0.003 (1.9; 3000 steps each), 1.027 (2.0: the stability edge 2.07 is near); the bulk
#: fluid stays at its own FRICTION_COURANT or below. 1.85 keeps the membrane within 1.5 % of k_BT.
ADDED_FRICTION_COURANT = 1.85
#: background pressure ratio p(d0)/p0 of the default EOS: 0, i.e. b = p0 (p = p0[(d/d0)^α − 1]). With
#: b = 0 the large positive pressure orders the stiff fluid: it ages and crystallises (fcc) and the
#: latent heat kept T_kin 2–6 % above k_BT (docs/fluid.md, "Temperature excess").
BACKGROUND_PRESSURE_RATIO = 0.0
#: Design Mach and Reynolds numbers of ``choose_parameters`` at the flow's u_max (paper: "Re < 0.3",
#: "Ma < 0.01"). The cost of a post passage is ∝ 1/(Re · friction Courant) where the friction binds and
#: ∝ 1/Ma where the sound speed binds (docs/fluid.md, "Time step"); near the paper's bounds with a margin.
MACH_TARGET = 0.008
REYNOLDS_TARGET = 0.25
#: Realised over nominal shear viscosity of the fluid in steady shear, by (kernel, particles per h³): the
#: pair-friction coefficients A, B follow from second moments with g(r) = 1, but this stiff fluid
#: (c ≈ 160 thermal speeds) has a strong correlation hole and a configurational stress, and it ages:
#: a fresh amorphous packing flows with 1.12–1.21 × the nominal η, and after ~5 τ of shear it has
#: settled at 1.42 × (reverse Poiseuille after 15 τ: 1.203 × the fresh-state calibration 1.18; plate
#: channels over 5–36 τ: 1.16–1.20 ×, docs/fluid.md "Viscosity calibration"). A and B are divided by the
#: steady-state factor, so that the measured viscosity of the sheared fluid is the input η (a fresh
#: packing flows ~15 % thinner for its first few τ). The factor depends on the design: 1.42 was measured
#: at Re 0.2, Ma 0.005 (c ≈ 158 µm/τ); at the default Re 0.25, Ma 0.008 (c ≈ 100–110 µm/τ, a softer
#: fluid) the same quick box flows 0.926 × as thick (0.919 ± 0.02 over fc 0.4–1.6 against 0.992 ± 0.013,
#: docs/fluid.md "Time step"), so the friction is raised by 1 + (1/0.926 − 1)/0.684 (the slope of the
#: time, now ``INNER_FRICTION_SLOPE``) = 1.117: 1.42/1.117 = 1.27 (CPU quick box, ±0.04). The full-size
#: case then gave 1.027 ± 0.004 × η_input at 1.27 (eight seeds, H100, session 24) and 0.991 ± 0.003 at
#: 1.30 (four seeds, CPU), so 1.29 would centre η; but at 1.29 the quick spin case moved from 1.010 to
#: 1.058 (three seeds each), which is not understood, so 1.27 stays (docs/fluid.md "Viscosity calibration").
#: Configurations not measured get 1 (uncalibrated), which the parameter report says.
VISCOSITY_CALIBRATION = {("lucy", 9.0): 1.27}


#: How the cytosol's C η is realised (docs/cells.md, "Viscosity contrast"): its pairs get the friction
#: factor s = 1 + (C − 1)/b, and with "matched" (the default) its particles get s × the solvent's mass and
#: moment of inertia as well (for s > 1), so that their friction rate, spin relaxation time and kinematic
#: viscosity are the solvent's and dt is not cut; the cytosol's density is s × the solvent's, which moves
#: nothing at Re < 0.3 but its own inertia (its Reynolds number becomes the solvent's, not 1/C of it).
#: "solvent": the solvent's mass, dt / s (the explicit friction of s λ binds), 5.8 × the steps at C = 5.
CYTOSOL_MASS = CYTOSOL_MASS_MODES[0]
#: Slope b of the realised shear viscosity against a friction factor s applied to every pair:
#: η(s)/η(1) = 1 + b (s − 1), less than 1 because part of η (kinetic, conservative) does not scale
#: with the friction. Measured in session 11 (CPU quick reverse-Poiseuille boxes of cytosol,
#: ``viscosity:inner_ratio``, the current design; docs/cells.md has the rows): over the plain fluid's
#: mean η of six seeds (318.8 ± 9.6 k_BT τ/µm³, ±6 % seed to seed), the least-squares slope through
#: (1, 1) is 0.769 for "matched" and 0.785 for "solvent" cytosol; with b = 0.78, C = 5 realises 5.00 and
#: C = 2 2.10. The old 0.684 (fitted at the old design) gives 5.6 for C = 5 now. Pairs of cytosol get
#: s = 1 + (C − 1)/b (docs/cells.md).
INNER_FRICTION_SLOPE = 0.78


#: Integrators of the pair friction + noise: "vv", velocity Verlet (DPD-VV, the friction force with the
#: half-step velocities, explicit); "midpoint", split: velocity Verlet for the conservative forces, then
#: the friction over dt by the implicit midpoint rule (``kernels/sdpd_friction.py``), solved by
#: ``FRICTION_ITERATIONS`` Chebyshev steps (one gather pass each).
FRICTION_SCHEMES = ("vv", "midpoint")
FRICTION_SCHEME = "vv"
FRICTION_ITERATIONS = 3
#: The Chebyshev interval's end over friction_rate: μ_max(M⁻¹Γ)/friction_rate is 0.97 in the equilibrated
#: fluid (power iteration, ``friction_spectrum_max``, 512 particles, three snapshots 0.963–0.966; the
#: correlation hole makes it less than the g(r) = 1 rate); 1.2 leaves a margin for denser spots.
FRICTION_SPECTRUM_RATIO = 1.2


@dataclasses.dataclass(frozen=True)
class SDPDParams:
    """One SDPD fluid in simulation units.

    Attributes:
        kernel: smoothing function, "lucy" or "wendland_c2".
        cutoff: support h of the smoothing function [µm].
        skin: Verlet-list skin [µm]; the list is rebuilt when a particle has moved skin/2.
        number_density: n [µm⁻³], particles per volume.
        density_ref: d0 [µm⁻³], reference of the EOS in kernel-density units (self term included).
        mass: particle mass m [k_BT τ²/µm²].
        inertia: particle moment of inertia I [k_BT τ²].
        kT: thermal energy [k_BT] (1 by the choice of units).
        eta: shear viscosity η [k_BT τ/µm³].
        zeta: bulk viscosity ζ [k_BT τ/µm³].
        p0, alpha, b: EOS p = p0 (d/d0)^α − b [k_BT/µm³].
        spin: SDPD with particle spins (angular momentum conserved) or plain Español–Revenga.
        thermal_noise: random pair forces on (off: deterministic SDPD, k_BT still sets nothing else).
        dt: time step [τ].
        viscosity_calibration: realised/nominal viscosity of the nominal A, B (``VISCOSITY_CALIBRATION``);
            the friction coefficients use η/κ and ζ/κ so that the realised viscosity is η.
        inner_viscosity_ratio: C = η_in/η (cytosol to solvent): pairs of two FLUID_INNER particles
            have s A, s B and √s the noise, s = ``inner_friction_scale``.
        cytosol_mass: ``CYTOSOL_MASS_MODES``: "matched", cytosol particles of ``inner_mass_scale`` × m
            and × I; "solvent", of m and I, and ``with_viscosity_ratio`` divides dt by s.
        friction_scheme: "vv" or "midpoint" (``FRICTION_SCHEMES``); friction_iterations: Chebyshev steps
            of "midpoint".
    """

    kernel: str
    cutoff: float
    skin: float
    number_density: float
    density_ref: float
    mass: float
    inertia: float
    kT: float
    eta: float
    zeta: float
    p0: float
    alpha: float
    b: float
    spin: bool
    thermal_noise: bool
    dt: float
    viscosity_calibration: float = 1.0
    inner_viscosity_ratio: float = 1.0
    cytosol_mass: str = CYTOSOL_MASS
    friction_scheme: str = FRICTION_SCHEME
    friction_iterations: int = FRICTION_ITERATIONS

    @property
    def friction_a(self) -> float:
        """A [k_BT τ/µm³]: coefficient of F_ij/(d_i d_j) on the full relative velocity."""
        eta, zeta = self.eta / self.viscosity_calibration, self.zeta / self.viscosity_calibration
        return 20.0 * eta / 3.0 - 4.0 * zeta if self.spin else 5.0 * eta / 3.0 - zeta

    @property
    def friction_b(self) -> float:
        """B [k_BT τ/µm³]: extra coefficient on the velocity component along e_ij."""
        eta, zeta = self.eta / self.viscosity_calibration, self.zeta / self.viscosity_calibration
        return 10.0 * zeta - 20.0 * eta / 3.0 if self.spin else 5.0 * (zeta + eta / 3.0)

    @property
    def reference_pressure_term(self) -> float:
        """p(d0)/d0² [k_BT µm³]: the pressure term of fluid at the reference density (0 for b = p0),
        the one frozen wall particles carry unless matched to the fluid (``walls``)."""
        return (self.p0 - self.b) / self.density_ref**2

    @property
    def sound_speed(self) -> float:
        """c = √(∂p/∂ρ) at d0 [µm/τ], ρ = m d the mass density."""
        return math.sqrt(self.alpha * self.p0 / (self.mass * self.density_ref))

    @property
    def friction_rate(self) -> float:
        """Velocity relaxation rate of one particle by pair friction [1/τ] (g(r) = 1 estimate):
        (A + B/3) n ∫F d³r / (m d0²). dt must resolve it (it, not the sound speed, limits dt)."""
        return ((self.friction_a + self.friction_b / 3.0) * self.number_density
                * smoothing_f_integral(self.kernel, self.cutoff) / (self.mass * self.density_ref**2))

    @property
    def spin_relaxation_time(self) -> float:
        """τ_ω = n I / A [τ]: spins relax to half the vorticity in this time."""
        return self.number_density * self.inertia / self.friction_a

    @property
    def inner_friction_scale(self) -> float:
        """s = 1 + (C − 1)/b: the friction factor of cytosol pairs that realises C η
        (b = ``INNER_FRICTION_SLOPE``; s = 1 for C = 1)."""
        return 1.0 + (self.inner_viscosity_ratio - 1.0) / INNER_FRICTION_SLOPE

    @property
    def inner_mass_scale(self) -> float:
        """Mass and moment of inertia of a cytosol particle over the solvent's: s for "matched" with
        s > 1 (the cytosol pairs' friction rate is then the solvent's), else 1 (for C < 1 a lighter
        cytosol would be faster than the sound limit allows, and its friction is below λ anyway)."""
        return max(1.0, self.inner_friction_scale) if self.cytosol_mass == "matched" else 1.0

    @property
    def vertex_mass_scale(self) -> float:
        """Mass of a membrane vertex over the solvent particle's: (1 + C)/2 for "matched" with C > 1, else
        1. A vertex feels the coupling friction of both sides, C γ on the cytosol's, so its friction rate
        grows as (1 + C)/2 (at C = 5 its explicit friction Courant number would be 3 × the validated
        C = 1 one, and the cell blows up within 10 steps); this mass keeps it at the C = 1 value."""
        return max(1.0, 0.5 * (1.0 + self.inner_viscosity_ratio)) if self.cytosol_mass == "matched" else 1.0

    @property
    def cytosol_friction_excess(self) -> float:
        """What the cytosol's own pair friction rate exceeds the solvent's λ by [1/τ]: (s/mass scale − 1) λ,
        0 for "matched" and for C ≤ 1."""
        return max(0.0, max(1.0, self.inner_friction_scale) / self.inner_mass_scale - 1.0) * self.friction_rate

    def with_viscosity_ratio(self, ratio: float, cytosol_mass: str | None = None) -> "SDPDParams":
        """The same fluid with cytosol of viscosity C η (``cytosol_mass``: a ``CYTOSOL_MASS_MODES``
        entry, default this one's); with "solvent" dt / s (for s > 1), so that the inner pairs'
        friction Courant number stays that of the outer fluid."""
        mode = self.cytosol_mass if cytosol_mass is None else cytosol_mass
        if mode not in CYTOSOL_MASS_MODES:
            raise InputError("cells.cytosol_mass", mode, f"one of {', '.join(CYTOSOL_MASS_MODES)}")
        d = dataclasses.replace(self, inner_viscosity_ratio=float(ratio), cytosol_mass=mode)
        # the ratio first: it is exactly 1 for "matched", so dt is bitwise that of C = 1 (batchable)
        return dataclasses.replace(d, dt=self.dt * (d.inner_mass_scale / max(1.0, d.inner_friction_scale)))

    def with_added_friction(self, extra_rate: float,
                            friction_courant: float = ADDED_FRICTION_COURANT) -> "SDPDParams":
        """The same fluid with dt ≤ friction_courant/(friction_rate + extra_rate) (and never longer than
        its own dt): for a fluid particle that also feels another explicit friction of rate
        ``extra_rate`` [1/τ], e.g. a cell's coupling (``CellsInFluid.coupling_friction_rate``), so that
        the sum stays below the measured limit (``ADDED_FRICTION_COURANT``)."""
        return dataclasses.replace(self, dt=min(self.dt, friction_courant / (self.friction_rate + extra_rate)))

    def coefficients(self, seed: int) -> SDPDCoefficients:
        c = SDPDCoefficients()
        c.kind = KERNEL_KINDS[self.kernel]
        c.h = self.cutoff
        c.friction_a = self.friction_a
        c.friction_b = self.friction_b
        c.spin_coupling = 1.0 if self.spin else 0.0
        noise = 1.0 if self.thermal_noise else 0.0
        c.noise_a = noise * math.sqrt(2.0 * self.kT * self.friction_a / self.dt)
        c.noise_ab = noise * math.sqrt(2.0 * self.kT * (self.friction_a + self.friction_b) / self.dt)
        c.seed = wp.uint32(seed & 0xFFFFFFFF)
        return c

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(friction_a=self.friction_a, friction_b=self.friction_b, sound_speed=self.sound_speed,
                 friction_rate=self.friction_rate, spin_relaxation_time=self.spin_relaxation_time)
        return d


def make_params(*, eta: float, sound_speed: float, number_density: float = 9.0, mass: float = 1.0,
                kT: float = 1.0, cutoff: float = 1.0, skin: float = 0.1, kernel: str = "lucy",
                alpha: float = 7.0, background_pressure_ratio: float = BACKGROUND_PRESSURE_RATIO,
                bulk_viscosity_ratio: float = 2.0 / 3.0, spin: bool = True, thermal_noise: bool = True,
                friction_courant: float = FRICTION_COURANT, sound_courant: float = 0.25, dt: float | None = None,
                inertia: float | None = None, viscosity_calibration: float | None = None,
                friction_scheme: str = FRICTION_SCHEME) -> SDPDParams:
    """SDPDParams from simulation-unit inputs.

    ``viscosity_calibration`` defaults to the measured factor of ``VISCOSITY_CALIBRATION`` (1 where
    the configuration was not measured).

    d0 = n: the self term W(0) of the kernel density and the correlation hole of g(r) nearly cancel
    (measured mean d ≈ 1.02 n for Lucy, h = 1 µm, n = 9 µm⁻³; an uncorrelated fluid would give
    n + W(0) = 1.23 n), so c is within a few % of the design value. p0 = c² m d0/α;
    b = (1 − background_pressure_ratio) p0, so p(d0) = ratio · p0 (default 0: b = p0, the Tait /
    "quasi-incompressible" form; see BACKGROUND_PRESSURE_RATIO for why not b = 0).
    dt = min(friction_courant / friction_rate, sound_courant h / c) unless given; the viscous limit
    0.125 h² ρ/η of SPH is looser than the friction one by construction. I defaults to the value that
    makes the spin relaxation rate equal the translational friction rate, I = A/(n · friction_rate).
    """
    if kernel not in KERNEL_KINDS:
        raise InputError("fluid.kernel", kernel, " or ".join(KERNEL_KINDS))
    if friction_scheme not in FRICTION_SCHEMES:
        raise InputError("fluid.friction_scheme", friction_scheme, " or ".join(FRICTION_SCHEMES))
    zeta = bulk_viscosity_ratio * eta
    if not 0.0 < bulk_viscosity_ratio <= 5.0 / 3.0:
        raise InputError("fluid.bulk_viscosity_ratio", bulk_viscosity_ratio, "0 < ζ/η ≤ 5/3")
    for key, val in (("eta", eta), ("sound_speed", sound_speed), ("number_density", number_density),
                     ("mass", mass), ("cutoff", cutoff), ("alpha", alpha)):
        if not val > 0.0:
            raise InputError(f"fluid.{key}", val, "> 0")
    d0 = number_density
    p0 = sound_speed**2 * mass * d0 / alpha
    if viscosity_calibration is None:
        viscosity_calibration = VISCOSITY_CALIBRATION.get((kernel, round(number_density * cutoff**3, 6)), 1.0)
    draft = SDPDParams(kernel, cutoff, skin, number_density, d0, mass, 1.0, kT, eta, zeta, p0, alpha,
                       (1.0 - background_pressure_ratio) * p0, spin, thermal_noise, 1.0,
                       float(viscosity_calibration))
    rate = draft.friction_rate
    if inertia is None:
        inertia = draft.friction_a / (number_density * rate)
    if dt is None:
        dt = min(friction_courant / rate, sound_courant * cutoff / sound_speed)
    return dataclasses.replace(draft, inertia=float(inertia), dt=float(dt), friction_scheme=friction_scheme)


def choose_parameters(number_density: float = 9.0, eta_phys_Pas: float = 1.2e-3,
                      temperature_K: float = 310.0, u_target_um_s: float = 1000.0,
                      length_scale_um: float = 10.0, cutoff_um: float = 1.0, kernel: str = "lucy",
                      alpha: float = 7.0, mach_target: float | None = None, reynolds_target: float | None = None,
                      mass: float = 1.0, skin_um: float = 0.1, bulk_viscosity_ratio: float = 2.0 / 3.0,
                      background_pressure_ratio: float = BACKGROUND_PRESSURE_RATIO, spin: bool = True,
                      thermal_noise: bool = True, friction_courant: float = FRICTION_COURANT,
                      friction_scheme: str = FRICTION_SCHEME):
    """Choose the SDPD parameters for a flow of speed u_target through a gap of size G.

    With k_BT = 1 and particle mass m (sets the thermal speed √(k_BT/m)), the simulation viscosity
    follows from the Reynolds number, since u_sim η_sim = u_phys η_phys ℓ³/k_BT =: K is fixed by the
    physical inputs: Re = m n G u_sim/η_sim = m n G K/η_sim² gives η_sim = √(m n G K / Re). The
    sound speed follows from Ma = u_sim/c, then p0 from c² = α p0/(m d0).

    Known limit: Re, Ma and the Courant numbers of dt do not depend on u_target, but the flow's speed
    over the thermal speed, u_sim/√(k_BT/m) = √(Re K/(n G)), grows as √u_target and the viscous
    heating with u_target: :data:`warpdld.scene.MAX_FLOW_SPEED_UM_S` bounds u_max where it stays
    within 0.5 % of k_BT (measured; 6 × 10⁴ k_BT at 1e12 µm/s).

    Args:
        number_density: n [µm⁻³]. eta_phys_Pas: η [Pa s]. temperature_K: T [K].
        u_target_um_s: u_max of the flow [µm/s]. length_scale_um: G, the gap [µm].
        cutoff_um: h [µm]. kernel: "lucy" | "wendland_c2". alpha: EOS exponent.
        mach_target, reynolds_target: design values of u/c and ρ G u/η (paper: Ma < 0.01, Re < 0.3);
            None: ``MACH_TARGET``, ``REYNOLDS_TARGET``.

    Returns:
        (SDPDParams, UnitSystem, report) with report holding Ma, Re, u_max in both unit systems,
        the time unit and step counts.
    """
    mach_target = MACH_TARGET if mach_target is None else mach_target
    reynolds_target = REYNOLDS_TARGET if reynolds_target is None else reynolds_target
    if not 0.0 < mach_target < 0.01:
        raise InputError("fluid.mach_target", mach_target, "0 < Ma < 0.01")
    if not 0.0 < reynolds_target < 0.3:
        raise InputError("fluid.reynolds_target", reynolds_target, "0 < Re < 0.3")
    if not u_target_um_s > 0.0:
        raise InputError("u_target_um_s", u_target_um_s, "> 0")
    K = u_target_um_s * 1e-6 * eta_phys_Pas * 1e-18 / (K_B * temperature_K) * 1e6  # [µm] in sim units
    eta_sim = math.sqrt(mass * number_density * length_scale_um * K / reynolds_target)
    u_sim = K / eta_sim
    params = make_params(eta=eta_sim, sound_speed=u_sim / mach_target, number_density=number_density,
                         mass=mass, cutoff=cutoff_um, skin=skin_um, kernel=kernel, alpha=alpha,
                         background_pressure_ratio=background_pressure_ratio,
                         bulk_viscosity_ratio=bulk_viscosity_ratio, spin=spin,
                         thermal_noise=thermal_noise, friction_courant=friction_courant,
                         friction_scheme=friction_scheme)
    units = UnitSystem.from_viscosity(temperature_K, eta_phys_Pas, eta_sim)
    rho = mass * number_density
    viscous_time = length_scale_um**2 * rho / eta_sim
    report = {
        "viscosity_calibration": params.viscosity_calibration,
        "mach": u_sim / params.sound_speed,
        "reynolds": rho * length_scale_um * u_sim / eta_sim,
        "u_max_sim": u_sim,
        "u_max_um_s": u_target_um_s,
        "thermal_speed_sim": math.sqrt(params.kT / mass),
        "time_unit_s": units.time_s,
        "mass_unit_kg": units.mass_kg,
        "dt_s": params.dt * units.time_s,
        "dt_limits": {"friction": friction_courant / params.friction_rate,
                      "sound": 0.25 * cutoff_um / params.sound_speed,
                      "viscous": 0.125 * cutoff_um**2 * rho / eta_sim},
        "steps_per_viscous_time_G2_over_nu": viscous_time / params.dt,
        "steps_per_traversal_G_over_u": length_scale_um / (u_sim * params.dt),
        "friction_rate_dt": params.friction_rate * params.dt,
        "neighbours_within_cutoff": 4.0 / 3.0 * math.pi * cutoff_um**3 * number_density,
    }
    return params, units, report


def periodic_pairs(x: np.ndarray, lengths, h: float):
    """(pairs [M, 2], minimum-image displacements x_i − x_j [M, 3]) of all pairs closer than h in a
    periodic box without row shift (host, float64)."""
    from scipy.spatial import cKDTree

    L = np.asarray(lengths, float)
    x = np.mod(np.asarray(x, float), L)
    pairs = cKDTree(x, boxsize=L).query_pairs(h, output_type="ndarray")
    return pairs, np.mod(x[pairs[:, 0]] - x[pairs[:, 1]] + 0.5 * L, L) - 0.5 * L


def chebyshev_coefficients(spectrum_end: float, iterations: int) -> tuple[float, list[tuple[float, float]]]:
    """Chebyshev iteration for (I + L) Δq = r with the spectrum of L in [0, ℓ] (ℓ = ``spectrum_end``):
    (1/θ of the first step, [(c_dir, c_res)] of the next ``iterations``), θ = 1 + ℓ/2, δ = ℓ/2
    (Saad, Iterative Methods for Sparse Linear Systems, Alg. 12.1)."""
    theta, delta = 1.0 + 0.5 * spectrum_end, max(0.5 * spectrum_end, 1e-12)
    sigma = theta / delta
    rho = 1.0 / sigma
    steps = []
    for _ in range(iterations):
        rho_next = 1.0 / (2.0 * sigma - rho)
        steps.append((rho_next * rho, 2.0 * rho_next / delta))
        rho = rho_next
    return 1.0 / theta, steps


class PairFrictionUpdate:
    """The "midpoint" scheme's friction step (``kernels/sdpd_friction.py``) for one Simulation.

    Use: the force pass is ``sdpd_kernels(..., split_friction=True)[1]`` with outputs
    (f, torque, ``self.f_fric``, ``self.torque_fric``); after all forces of the step, before the second
    half kick, ``apply(sim)`` advances v and ω by the friction and noise of the whole step.
    The Chebyshev interval ends at ℓ = ½ dt · FRICTION_SPECTRUM_RATIO · friction_rate · max(1, s),
    s the cytosol's pair friction scale (``spectrum_ratio`` replaces FRICTION_SPECTRUM_RATIO).

    Known limit: modes of M⁻¹Γ above the interval are not damped by the Chebyshev polynomial, and more
    steps amplify them; the ratio must bound the configuration's spectrum (``friction_spectrum_max``)."""

    def __init__(self, params: SDPDParams, particle_count: int, device, spectrum_ratio: float = FRICTION_SPECTRUM_RATIO):
        self.params = params
        n = particle_count
        self.f_fric = wp.zeros(n, dtype=wp.vec3, device=device)
        self.torque_fric = wp.zeros(n, dtype=wp.vec3, device=device)
        self._res = [wp.zeros(n, dtype=wp.vec3, device=device) for _ in range(2)]
        self._dir = [wp.zeros(n, dtype=wp.vec3, device=device) for _ in range(2)]
        self._friction_of_dir = [wp.zeros(n, dtype=wp.vec3, device=device) for _ in range(2)]
        self.spectrum_end = 0.5 * params.dt * spectrum_ratio * (params.friction_rate + params.cytosol_friction_excess)
        self.inv_theta, self.steps = chebyshev_coefficients(self.spectrum_end, params.friction_iterations)

    def apply(self, sim):
        from warpdld.kernels import sdpd_friction as kf

        m, s, nb, p = sim.model, sim.state, sim.neighbours, self.params
        n = m.particle_count
        common = [m.particle_type, m.particle_mass, m.particle_inertia, sim.membrane_first]
        out = [s.particle_v, s.particle_omega, *self._res, *self._dir]
        wp.launch(kf.friction_start, n, inputs=common + [self.f_fric, self.torque_fric, p.dt, self.inv_theta],
                  outputs=out, device=sim.device)
        for c_dir, c_res in self.steps:
            wp.launch(kf.pair_friction_of_field, n,
                      inputs=[s.particle_x, self._dir[0], self._dir[1], sim.pressure_terms, m.particle_replica,
                              sim.replica_contrast, m.box, sim.coefficients,
                              sim.membrane_first, nb.index, nb.count],
                      outputs=self._friction_of_dir, device=sim.device)
            wp.launch(kf.friction_iterate, n,
                      inputs=common + [*self._friction_of_dir, 0.5 * p.dt, c_dir, c_res],
                      outputs=out, device=sim.device)


def friction_spectrum_max(sim, iterations: int = 60, seed: int = 0) -> float:
    """Largest eigenvalue [1/τ] of M⁻¹Γ, the pair-friction matrix of the simulation's current
    configuration (power iteration with ``pair_friction_of_field``; fluid particles only)."""
    from warpdld.kernels import sdpd_friction as kf

    m, s, nb = sim.model, sim.state, sim.neighbours
    n = m.particle_count
    free = (m.particle_type.numpy() != 2) & (np.arange(n) < sim.membrane_first)
    mass = m.particle_mass.numpy().astype(np.float64)[:, None]
    inertia = m.particle_inertia.numpy().astype(np.float64)[:, None]
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(2, n, 3)) * free[None, :, None]
    fv, fw = (wp.zeros(n, dtype=wp.vec3, device=sim.device) for _ in range(2))
    mu = 0.0
    for _ in range(iterations):
        zv, zw = (wp.array(a.astype(np.float32), dtype=wp.vec3, device=sim.device) for a in z)
        wp.launch(kf.pair_friction_of_field, n,
                  inputs=[s.particle_x, zv, zw, sim.pressure_terms, m.particle_replica, sim.replica_contrast, m.box,
                          sim.coefficients, sim.membrane_first,
                          nb.index, nb.count], outputs=[fv, fw], device=sim.device)
        gv, gw = -fv.numpy().astype(np.float64) / mass, -fw.numpy().astype(np.float64) / inertia
        gv *= free[:, None]
        gw *= free[:, None]
        norm = (mass * z[0] ** 2).sum() + (inertia * z[1] ** 2).sum()
        mu = ((mass * z[0] * gv).sum() + (inertia * z[1] * gw).sum()) / norm
        scale = math.sqrt((mass * gv**2).sum() + (inertia * gw**2).sum())
        z = np.stack([gv, gw]) / scale
    return float(mu)
