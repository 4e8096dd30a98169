"""SDPD fluid cases: ``temperature``, ``viscosity``, ``spin``, ``compressibility``, ``spin-rotation``.

All run the production parameter set of ``choose_parameters()`` (Lucy, h = 1 µm, n = 9 µm⁻³, u =
1 mm/s, G = 10 µm) except ``compressibility``, which needs a soft fluid (c = 20 µm/τ) to make the
density fluctuations and the sound period measurable. ``quick``: a few thousand particles on a CPU;
full: 10⁴–10⁵ particles on one GPU. Boxes are lattice multiples (``lattice_lengths``) so the
initial density is uniform.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import warp as wp

from warpdld.cells import weigh_cytosol
from warpdld.errors import InputError
from warpdld.fluid import PairFrictionUpdate, choose_parameters, make_params, periodic_pairs
from warpdld.kernels.particle_types import FLUID_INNER
from warpdld.kernels.sdpd_forces import sdpd_kernels
from warpdld.kernels.sdpd_smoothing import KERNEL_KINDS
from warpdld.kernels.sdpd_smoothing import smoothing_f_host
from warpdld.model import fluid_box_positions, lattice_lengths, make_fluid_box, make_model, make_state
from warpdld.scene import CYTOSOL_MASS_MODES
from warpdld.simulation import Simulation

from . import Row, check, register


class SplitFrictionSimulation(Simulation):
    """A fluid box (no walls, no cells) stepped with ``params.friction_scheme`` = "midpoint": the split
    force pass, then the friction step ``PairFrictionUpdate.apply`` right after it, before the second
    half kick (the order ``Simulation.step`` is to take: after all forces, before the second half kick).
    Not on the first force evaluation of the constructor (there is no step to integrate)."""

    friction_schemes = ("midpoint",)

    def _compute_forces(self):
        m, s, p, nb = self.model, self.state, self.params, self.neighbours
        n = m.particle_count
        if not hasattr(self, "friction"):
            self.friction = PairFrictionUpdate(p, n, self.device)
            self._kernels = sdpd_kernels(False, self.has_contrast, split_friction=True)
            first = True
        else:
            first = False
        density, forces = self._kernels
        wp.launch(density, n, inputs=self._density_inputs(self.membrane_first),
                  outputs=[s.particle_density, self.pressure_terms], device=self.device)
        wp.launch(forces, n, inputs=self._force_inputs(self.membrane_first),
                  outputs=[s.particle_f, s.particle_torque, self.friction.f_fric, self.friction.torque_fric],
                  device=self.device)
        if not first:
            self.friction.apply(self)


def make_simulation(model, state, params, **kw) -> Simulation:
    """Simulation of a fluid box for ``params.friction_scheme``."""
    cls = Simulation if params.friction_scheme == "vv" else SplitFrictionSimulation
    return cls(model, state, params, **kw)


def _params(friction_courant: float = 0.0, friction_scheme: str = "", friction_iterations: int = 0,
            reynolds_target: float = 0.0, mach_target: float = 0.0):
    """The production parameter set, optionally at another friction Courant number / scheme / design
    Re, Ma (0 / "": the defaults)."""
    kw = {}
    if reynolds_target:
        kw["reynolds_target"] = float(reynolds_target)
    if mach_target:
        kw["mach_target"] = float(mach_target)
    if friction_courant:
        kw["friction_courant"] = float(friction_courant)
    if friction_scheme:
        kw["friction_scheme"] = str(friction_scheme)
    params, _, _ = choose_parameters(**kw)
    if friction_iterations:
        params = dataclasses.replace(params, friction_iterations=int(friction_iterations))
    return params


def _sim(cells, params, device, seed, velocity=None, periodic=(True, True, True), inner: bool = False):
    """Periodic fluid box; ``inner``: every particle FLUID_INNER (pairs with the cytosol's C η)."""
    L = lattice_lengths(cells, params.number_density)
    model, state = make_fluid_box(L, params, device=device, seed=seed, velocity=velocity, periodic=periodic)
    if inner:
        model.particle_type.fill_(int(FLUID_INNER))
        weigh_cytosol(model, state, np.ones(model.particle_count, bool), params.inner_mass_scale)
    return make_simulation(model, state, params, device=device, seed=seed + 1000), np.array(L)


def _thermalise(sim, steps: int, every: int = 20):
    """Warm-up with velocity and spin rescaling to k_BT every ``every`` steps. The lattice start
    relaxes into the liquid structure over ~0.05 τ, and the potential energy it releases sits in
    long-wavelength sound modes that the pair friction damps only at 2ν k²; rescaling drains it.
    Used only before sampling, never while measuring."""
    p = sim.params
    for _ in range(max(1, steps // every)):
        sim.run(every)
        v = sim.state.particle_v.numpy()
        v -= v.mean(0)
        v *= math.sqrt(3.0 * p.kT / (p.mass * (v**2).sum(1).mean()))
        sim.state.particle_v.assign(v)
        if p.spin:
            w = sim.state.particle_omega.numpy()
            sim.state.particle_omega.assign(w * math.sqrt(3.0 * p.kT / (p.inertia * (w**2).sum(1).mean())))


@register("temperature")
def temperature(device: str, quick: bool, friction_courant: float = 0.0, friction_scheme: str = "",
                friction_iterations: int = 0, **opts) -> list[Row]:
    """Periodic box at rest: ⟨m v²⟩/3 and ⟨I ω²⟩/3 against k_BT; total momentum Σ m v conserved
    (measured from the end of the rescaled warm-up). The jittered lattice start holds ~7 k_BT per
    particle of excess potential energy; the warm-up (0.1 τ, rescaled) lets the structure relax so
    that its heat release no longer biases T_kin (docs/fluid.md, "Temperature excess"). Options
    ``friction_courant``, ``friction_scheme``, ``friction_iterations``: the production set at another
    friction_rate · dt or friction integrator (0 / "": the defaults; docs/fluid.md, "Time step")."""
    params = _params(friction_courant, friction_scheme, friction_iterations)
    cells, t_warm, t_sample = ((8, 8, 8), 0.1, 0.3) if quick else ((40, 40, 40), 0.15, 0.5)
    sim, _ = _sim(cells, params, device, seed=11)
    n = sim.model.particle_count
    mass = sim.model.particle_mass.numpy().astype(np.float64)
    _thermalise(sim, int(t_warm / params.dt))
    every = max(1, int(round(5e-4 / params.dt)))  # ~ one kinetic-energy correlation time (1/friction rate)
    samples = max(20, int(t_sample / (every * params.dt)))
    p_start = (mass[:, None] * sim.state.particle_v.numpy()).sum(0)
    t_trans, t_rot, drift = [], [], 0.0
    for _ in range(samples):
        sim.run(every)
        v = sim.state.particle_v.numpy().astype(np.float64)
        w = sim.state.particle_omega.numpy().astype(np.float64)
        p = (mass[:, None] * v).sum(0)
        drift = max(drift, float(np.abs(p - p_start).max()))
        v -= p / mass.sum()
        t_trans.append((mass[:, None] * v**2).sum() / (3 * n - 3))
        t_rot.append((params.inertia * w**2).mean())
    tol = 0.02 if quick else 0.01
    thermal_momentum = math.sqrt(n * params.mass * params.kT)  # |P| of uncorrelated thermal noise
    extra = dict(particles=n, steps=int(t_warm / params.dt) + samples * every, dt=params.dt,
                 friction_rate_dt=params.friction_rate * params.dt, friction_scheme=params.friction_scheme,
                 friction_iterations=params.friction_iterations, seed=sim.seed)
    return [
        check("temperature", "translational_temperature", np.mean(t_trans), params.kT, "k_BT", tol,
              relative=True, stderr=_block_stderr(t_trans), **extra),
        check("temperature", "rotational_temperature", np.mean(t_rot), params.kT, "k_BT", tol,
              relative=True, stderr=_block_stderr(t_rot), **extra),
        check("temperature", "momentum_drift_over_thermal_momentum", drift / thermal_momentum, 0.0, "1",
              1e-4, **extra),
    ]


def _block_stderr(series, blocks: int = 10) -> float:
    """Standard error of the mean of a correlated series from ``blocks`` block means."""
    a = np.asarray(series, float)
    m = len(a) // blocks * blocks
    if m < blocks:
        return float("nan")
    return float(a[:m].reshape(blocks, -1).mean(1).std(ddof=1) / math.sqrt(blocks))


#: Shearing time [τ] before the reverse-Poiseuille profile is sampled, (full, quick): the fresh packing
#: ages under shear and its viscosity settles after ~5 τ (``fluid.VISCOSITY_CALIBRATION``).
STEADY_SHEAR_TAU = {False: 15.0, True: 8.0}
#: Peak shear rate 4 u_max/(L_y/2) [1/τ] of the reverse-Poiseuille profile, the same in the quick and
#: full boxes: the sheared fluid thins at high rates (quick box, 8 τ: η/η_input 1.02 at 0.7/τ, 0.85 at
#: 2.4/τ). 0.693362/τ is that of the full box at u_max = 2 µm/τ (L_y/2 = 11.54 µm), about 2 × the wall
#: shear rate of the production plate channel and the DLD gap.
PEAK_SHEAR_RATE = 0.693362


@functools.lru_cache(maxsize=4)
def _reverse_poiseuille(device: str, quick: bool, u_max: float = 0.0, relax_tau: float = 0.0,
                        width_cells: int = 0, inner_ratio: float = 0.0, friction_courant: float = 0.0,
                        friction_scheme: str = "", friction_iterations: int = 0, sample_tau: float = 0.0,
                        reynolds_target: float = 0.0, mach_target: float = 0.0, seed: int = 21,
                        cytosol_mass: str = ""):
    """Reverse Poiseuille flow (force +f for y < Ly/2, −f above), started from rest and sheared for
    ``STEADY_SHEAR_TAU`` (≥ 6 slowest-mode times τ₁ = ρ/(η k₁²), profile error e^−6 ~ 0.2 %) before
    sampling. Returns the η of the parabola fit, the spin-vs-vorticity fit, the profiles, and the run's
    parameters. ``inner_ratio`` C > 0: every particle is cytosol (FLUID_INNER) of viscosity C η, its
    mass and time step as a cell scene has them (``cytosol_mass``, "" the default
    ``fluid.CYTOSOL_MASS``); the expected η is then C η.

    Spin: mean ω_z against ½(∇×v)_z = −½ ∂u/∂y of the *measured* profile, over the two high-shear
    bands (|y − reversal| ≤ Ly/8, where |½∇×v| ≥ ½ its maximum), in integral form: Σ ω_z dy over the
    band against −½ Δu across it (equivalent to the vorticity-weighted mean, with no numerical
    derivative). Low-shear bins (near the profile's extrema, where ½∇×v → 0) carry only noise in a
    ratio and are left out. The bin-wise least-squares slope of ω on the central-difference
    ½∇×v over the same bins is reported as well (noisier). ``friction_*``: as in ``temperature``."""
    params = _params(friction_courant, friction_scheme, friction_iterations, reynolds_target, mach_target)
    if inner_ratio:
        params = params.with_viscosity_ratio(inner_ratio, cytosol_mass or None)
    eta = params.eta * (inner_ratio or 1.0)
    cells, bins = ((6, 16, 6), 16) if quick else ((12, 48, 12), 48)
    if width_cells:
        cells = (width_cells, cells[1], width_cells)
    L = np.array(lattice_lengths(cells, params.number_density))
    half = 0.5 * L[1]
    n = params.number_density
    u_max = u_max or PEAK_SHEAR_RATE * half / 4.0
    f = 8.0 * eta * u_max / (n * half**2)

    def shape(y):
        return np.where(y < half, y * (half - y), -(y - half) * (L[1] - y))

    sim, _ = _sim(cells, params, device, seed=seed, inner=bool(inner_ratio))
    sim.model.set_body_force((f, 0.0, 0.0), flip=True)
    rho = params.mass * (params.inner_mass_scale if inner_ratio else 1.0) * n
    tau = rho / (eta * (2.0 * math.pi / L[1]) ** 2)  # slowest mode
    # the lattice start must first become amorphous (its global Q6 bond order falls from 0.24 to 0.02
    # by 2 τ; a lattice-memory fluid shears in layers, with a lower viscosity), then age to the steady
    # sheared state the calibration refers to
    relax = int(max(6.0 * tau, relax_tau or STEADY_SHEAR_TAU[quick]) / params.dt)
    every = max(1, int(round(5e-4 / params.dt)))
    samples = int((sample_tau or (0.3 if quick else 1.0)) / (every * params.dt))
    sim.run(relax)
    vsum, wsum, cnt = np.zeros(bins), np.zeros(bins), np.zeros(bins)
    yc = (np.arange(bins) + 0.5) * L[1] / bins
    g = shape(yc)
    kappas = []  # the parabola's amplitude of each snapshot: its block error is the error bar of η
    for _ in range(samples):
        sim.run(every)
        x = sim.state.particle_x.numpy()
        b = np.minimum((x[:, 1] / L[1] * bins).astype(int), bins - 1)
        vs = np.bincount(b, sim.state.particle_v.numpy()[:, 0], bins)
        cs = np.bincount(b, minlength=bins)
        vsum += vs
        wsum += np.bincount(b, sim.state.particle_omega.numpy()[:, 2], bins)
        cnt += cs
        us = vs / np.maximum(cs, 1)
        kappas.append(float((us * g).sum() / (g * g).sum()))
    u, w = vsum / cnt, wsum / cnt
    kappa = float((u * g).sum() / (g * g).sum())
    dy = L[1] / bins
    half_vorticity = -0.5 * (np.roll(u, -1) - np.roll(u, 1)) / (2.0 * dy)  # ½ (∇×v)_z = −½ ∂u/∂y, local
    high = np.abs(half_vorticity) >= 0.5 * np.abs(half_vorticity).max()
    # integral form over the two high-shear bands around the force reversals (y = 0 ≡ Ly, y = Ly/2):
    # Σ_band ω_z dy against −½ [u(y_hi) − u(y_lo)] (edges: mean of the adjacent bins). It needs no
    # numerical derivative, so the profile's noise enters once, not once per bin pair.
    q = bins // 8  # band: ±Ly/8 around a reversal, where |½∇×v| ≥ ½ its maximum
    num = den = 0.0
    for centre in (0, bins // 2):
        idx = np.arange(centre - q, centre + q) % bins
        lo, hi = (centre - q) % bins, (centre + q) % bins
        u_lo = 0.5 * (u[lo] + u[(lo - 1) % bins])
        u_hi = 0.5 * (u[hi] + u[(hi - 1) % bins])
        band_w, band_v = w[idx].sum() * dy, -0.5 * (u_hi - u_lo)
        sign = np.sign(band_v)
        num, den = num + sign * band_w, den + sign * band_v
    spin_ratio = float(num / den)
    spin_ratio_binwise = float((w[high] * half_vorticity[high]).sum() / (half_vorticity[high] ** 2).sum())
    info = dict(particles=sim.model.particle_count, box_um=L.tolist(), body_force=f, u_max=kappa * half**2 / 4,
                steps=relax + samples * every, dt=params.dt, friction_rate_dt=params.friction_rate * params.dt,
                friction_scheme=params.friction_scheme, friction_iterations=params.friction_iterations, bins=bins, seed=sim.seed, start="rest",
                relax_over_slowest_mode_time=relax * params.dt / tau, inner_viscosity_ratio=inner_ratio or 1.0,
                cytosol_mass=params.cytosol_mass, inner_friction_scale=params.inner_friction_scale,
                inner_mass_scale=params.inner_mass_scale if inner_ratio else 1.0)
    spin_info = dict(info, high_shear_bins=int(high.sum()), spin_ratio_binwise_fit=spin_ratio_binwise,
                     bin_ratios_high_shear=(w[high] / half_vorticity[high]).round(4).tolist())
    info["eta_stderr"] = f * n / (2.0 * kappa) * _block_stderr(kappas, blocks=5) / kappa
    return dict(eta=f * n / (2.0 * kappa), expected_eta=eta, spin_ratio=spin_ratio, params=params, info=info,
                spin_info=spin_info, profile_u=u.tolist(), profile_omega=w.tolist())


@register("viscosity")
def viscosity(device: str, quick: bool, u_max: float = 0.0, relax_tau: float = 0.0, width_cells: int = 0,
              inner_ratio: float = 0.0, friction_courant: float = 0.0, friction_scheme: str = "",
              friction_iterations: int = 0, sample_tau: float = 0.0, reynolds_target: float = 0.0,
              mach_target: float = 0.0, seed: int = 21, cytosol_mass: str = "", **opts) -> list[Row]:
    """η fitted to the reverse-Poiseuille profile, against the input η. Options: ``u_max`` [µm/τ] of the
    profile (default: ``PEAK_SHEAR_RATE`` × L_y/8, 2.0 full, 0.66 quick), ``relax_tau`` [τ] the least
    time sheared before sampling (default ``STEADY_SHEAR_TAU``; at least 6 slowest-mode times),
    ``width_cells`` the box's lattice cells along x and z (0: 6 quick, 12 full), ``inner_ratio`` C:
    the fluid is all cytosol with the viscosity contrast C; the row is then the contrast realised,
    η_cytosol over the plain fluid's η measured in the same box by the same method (so the box's own
    bias cancels), against C (0: the plain fluid's η against the input). ``friction_*``: as in
    ``temperature``; ``sample_tau`` [τ]: the sampling window (0: 0.3 quick, 1 full); the row's
    ``eta_stderr`` is the block error of the per-snapshot parabola fits; ``reynolds_target``,
    ``mach_target``: another design of ``choose_parameters`` (0: the defaults); ``seed``: of the lattice
    jitter (the noise's is seed + 1000); ``cytosol_mass`` with ``inner_ratio``: a
    ``scene.CYTOSOL_MASS_MODES`` entry ("": the default)."""
    if cytosol_mass and cytosol_mass not in CYTOSOL_MASS_MODES:
        raise InputError("--cytosol-mass", cytosol_mass, f"one of {', '.join(CYTOSOL_MASS_MODES)}")
    if not u_max >= 0.0:
        raise InputError("--u-max", u_max, "a speed >= 0 µm/τ (0: the default)")
    if not relax_tau >= 0.0:
        raise InputError("--relax-tau", relax_tau, "a time >= 0 τ (0: the default)")
    if width_cells != 0 and not 4 <= width_cells <= 64:
        raise InputError("--width-cells", width_cells, "0 (the default) or 4 to 64 lattice cells")
    if not (inner_ratio == 0.0 or 0.1 <= inner_ratio <= 20.0):
        raise InputError("--inner-ratio", inner_ratio, "0 (plain fluid) or a viscosity contrast 0.1 to 20")
    if not sample_tau >= 0.0:
        raise InputError("--sample-tau", sample_tau, "a time >= 0 τ (0: the default)")
    fric = (float(friction_courant), str(friction_scheme), int(friction_iterations), float(sample_tau),
            float(reynolds_target), float(mach_target), int(seed))
    r = _reverse_poiseuille(device, quick, float(u_max), float(relax_tau), int(width_cells), float(inner_ratio), *fric,
                            cytosol_mass=str(cytosol_mass))
    if inner_ratio:
        plain = _reverse_poiseuille(device, quick, float(u_max), float(relax_tau), int(width_cells), 0.0, *fric)
        return [check("viscosity", "viscosity_contrast", r["eta"] / plain["eta"], float(inner_ratio), "",
                      0.05 if quick else 0.03, relative=True, cytosol_eta=r["eta"], plain_eta=plain["eta"],
                      input_eta=plain["params"].eta, **r["info"])]
    return [check("viscosity", "shear_viscosity", r["eta"], r["expected_eta"], "k_BT τ/µm³",
                  0.05 if quick else 0.03, relative=True, **r["info"])]


@register("spin")
def spin(device: str, quick: bool, friction_courant: float = 0.0, friction_scheme: str = "",
         friction_iterations: int = 0, sample_tau: float = 0.0, **opts) -> list[Row]:
    """Mean spin against half the local vorticity of the measured profile (least-squares slope of
    ω_z on ½(∇×v)_z over the high-shear bins)."""
    r = _reverse_poiseuille(device, quick, 0.0, 0.0, 0, 0.0, float(friction_courant), str(friction_scheme),
                            int(friction_iterations), float(sample_tau), 0.0, 0.0, 21)  # the viscosity case's run
    # (the same positional key as there, so the cached run is reused)
    return [check("spin", "spin_over_half_vorticity", r["spin_ratio"], 1.0, "1", 0.05, **r["spin_info"])]


def _eos_sound_speed(params, d_mean: float) -> float:
    """Isothermal sound speed from the EOS at the measured mean kernel density, plus the ideal-gas
    (kinetic) part: c² = [α p0 (d/d0)^(α−1)/d0 + k_BT]/m."""
    dp = params.alpha * params.p0 * (d_mean / params.density_ref) ** (params.alpha - 1) / params.density_ref
    return math.sqrt((dp + params.kT) / params.mass)


def _lucy_transform(k: float, h: float) -> float:
    """Ŵ(k) = ∫ W(r) sin(kr)/(kr) d³r of the Lucy kernel (numerical, 1 − k²h²/24 + …)."""
    r = np.linspace(0.0, h, 4001)[1:]
    q = r / h
    w = 105.0 / (16.0 * math.pi * h**3) * (1 + 3 * q) * (1 - q) ** 3
    return float(np.trapezoid(4.0 * math.pi * r**2 * w * np.sinc(k * r / math.pi), r))


def _virial_pressure(x, v, density, params, lengths) -> float:
    """Mechanical pressure [k_BT/µm³] of a periodic snapshot (host, float64): kinetic Σ m v²/(3V) plus
    the virial of the conservative SDPD pair forces, (1/3V) Σ_pairs (p_i/d_i² + p_j/d_j²) F(r) r².
    Friction and noise add nothing on average at rest."""
    h = params.cutoff
    pairs, d = periodic_pairs(x, lengths, h)
    r2 = (d * d).sum(1)
    F = smoothing_f_host(params.kernel, np.sqrt(r2), h)
    dens = np.asarray(density, float)
    pt = (params.p0 * (dens / params.density_ref) ** params.alpha - params.b) / dens**2
    volume = float(np.prod(lengths))
    kinetic = params.mass * (np.asarray(v, float) ** 2).sum() / (3.0 * volume)
    return kinetic + float(((pt[pairs[:, 0]] + pt[pairs[:, 1]]) * F * r2).sum() / (3.0 * volume))


def _measured_equation_of_state(params, cells, device, quick: bool):
    """P(ρ) of the particle system at rest at n (1 + ε), ε ∈ {−2 %, 0, +2 %}, same EOS constants and dt:
    boxes thermalised for 2 τ, then the virial pressure averaged over snapshots. Returns
    (c_T from the slope dP/dρ [µm/τ], its standard error, pressures, mean kernel densities)."""
    strains = (-0.02, 0.0, 0.02)
    t_run = 1.0 if quick else 4.0
    pressures, errors, densities = [], [], []
    for q, e in enumerate(strains):
        pe = dataclasses.replace(params, number_density=params.number_density * (1.0 + e))
        sim, L = _sim(cells, pe, device, seed=33 + q)
        _thermalise(sim, int(2.0 / params.dt))
        gap = max(1, int(round(0.05 / params.dt)))
        series, dbar = [], []
        for _ in range(int(t_run / (gap * params.dt))):
            sim.run(gap)
            dens = sim.state.particle_density.numpy()
            series.append(_virial_pressure(sim.state.particle_x.numpy(), sim.state.particle_v.numpy(), dens,
                                           params, L))
            dbar.append(float(dens.mean()))
        pressures.append(float(np.mean(series)))
        errors.append(_block_stderr(series, blocks=5))
        densities.append(float(np.mean(dbar)))
    rho = params.mass * params.number_density * (1.0 + np.array(strains))
    slope = float(np.polyfit(rho, pressures, 1)[0])
    slope_err = math.hypot(errors[0], errors[2]) / (rho[2] - rho[0])
    c = math.sqrt(slope)
    return c, 0.5 * slope_err / c, pressures, densities


@register("compressibility")
def compressibility(device: str, quick: bool, **opts) -> list[Row]:
    """Sound speed of a soft fluid (c = 20 µm/τ design) three ways: a standing wave, the measured
    equation of state and S(k).

    The three measurements of its compressibility:

    1. the speed c_wave of a standing sound wave v_x = A sin(kx) (longest mode of a long box) from a
       damped-cosine fit of its amplitude, c_wave = √(ω² + γ²)/k;
    2. the equation of state the particles actually follow: the virial pressure P at n (1 ± 2 %)
       (``_measured_equation_of_state``), c_T = √(dP/dρ). The wave is isothermal (the pair friction
       thermostats it), so c_wave must equal c_T: row ``sound_speed_wave_vs_measured_eos``;
    3. S(k) = ⟨|Σ e^{ik·x}|²⟩/N at the smallest k along x, in a box at rest, against the compressibility
       equation S(0) = k_BT/(m c_T²) with the measured wave speed: fluctuations against response (a
       check that fails when the long-wavelength modes are hotter than k_BT). The EOS acts on the
       kernel-smoothed density, so (mean field) S(k) = 1/(1 + (m c²/k_BT − 1) Ŵ(k)²); each S(k) is
       mapped back to S(0) with it (a 6 % correction at k h = 0.8).

    The input EOS p = p0 (d/d0)^α − b is not the particles' P(ρ): its mean-field slope treats the
    kernel density d as ∝ n, while d = W(0) + Σ_{j≠i} W grows more slowly than n (the self term
    W(0) ≈ 0.23 d̄ does not grow at all) and the virial of the pair forces is not p(d̄). That value,
    c_input_eos = √([p′(d̄) + k_BT]/m), is reported beside row 2 with the ratio c_T/c_input_eos;
    ``fluid.sound_speed`` and every Ma the code reports use the input value (docs/fluid.md)."""
    from scipy.optimize import curve_fit

    params = make_params(eta=20.0, sound_speed=20.0)
    cells = (48, 5, 5) if quick else (96, 16, 16)
    L = np.array(lattice_lengths(cells, params.number_density))
    k = 2.0 * math.pi / L[0]
    amp = 2.0
    sim, _ = _sim(cells, params, device, seed=31,
                  velocity=lambda x: np.stack([amp * np.sin(k * x[:, 0]), 0 * x[:, 0], 0 * x[:, 0]], -1))
    n_part = sim.model.particle_count
    period = 2.0 * math.pi / (k * params.sound_speed)
    every = max(1, int(period / params.dt / 40))
    t, a, dens = [], [], []
    for s in range(int(1.5 * period / params.dt / every)):
        x = sim.state.particle_x.numpy()
        a.append(2.0 * float((sim.state.particle_v.numpy()[:, 0] * np.sin(k * x[:, 0])).mean()))
        t.append(s * every * params.dt)
        dens.append(float(sim.state.particle_density.numpy().mean()))
        sim.run(every)
    t, a = np.array(t), np.array(a)
    (fa, gamma, omega, phase), _ = curve_fit(lambda t, A, g, w, p: A * np.exp(-g * t) * np.cos(w * t + p),
                                             t, a, p0=(amp, 1.0, k * params.sound_speed, 0.0))
    c_wave = math.sqrt(omega**2 + gamma**2) / k
    c_eos = _eos_sound_speed(params, float(np.mean(dens)))
    eos_cells = (12, 12, 12) if quick else (24, 24, 24)
    c_t, c_t_err, pressures, eos_densities = _measured_equation_of_state(params, eos_cells, device, quick)
    # equilibrium density fluctuations, separate box at rest
    cells_s, modes, t_run = ((16, 5, 5), (1, 2), 20.0) if quick else ((64, 12, 12), (1, 2, 3), 200.0)
    sim_s, Ls = _sim(cells_s, params, device, seed=32)
    _thermalise(sim_s, int(2.0 / params.dt))
    ks = [m * 2.0 * math.pi / Ls[0] for m in modes]
    gap = max(1, int(round(0.05 / params.dt)))
    samples = int(t_run / (gap * params.dt))
    n_s = sim_s.model.particle_count
    series = np.zeros((samples, len(ks)))
    for i in range(samples):
        sim_s.run(gap)
        xx = sim_s.state.particle_x.numpy()[:, 0].astype(np.float64)
        for q, kq in enumerate(ks):
            series[i, q] = abs(np.exp(1j * kq * xx).sum()) ** 2 / n_s
    sk = series.mean(0)
    wk = np.array([_lucy_transform(kq, params.cutoff) for kq in ks])
    s0_from_k = 1.0 / (1.0 + (1.0 / sk - 1.0) / wk**2)
    s0_series = 1.0 / (1.0 + (1.0 / np.maximum(series.mean(1, keepdims=True), 1e-12) - 1.0) / wk**2)
    s0_meas = float(s0_from_k.mean())
    s0_eos = params.kT / (params.mass * c_eos**2)
    s0 = params.kT / (params.mass * c_wave**2)  # compressibility equation with the measured c_T
    tol_s = 0.3 if quick else 0.15
    extra = dict(particles=n_part, dt=params.dt, mean_density=float(np.mean(dens)), c_design=params.sound_speed,
                 seed=sim.seed, wavelength_um=float(L[0]))
    return [
        check("compressibility", "sound_speed_wave_vs_measured_eos", c_wave, c_t, "µm/τ", 0.08 if quick else 0.05,
              relative=True, damping_rate=float(gamma), c_measured_eos_stderr=c_t_err,
              c_input_eos=c_eos, measured_over_input_eos=c_t / c_eos,
              eos_number_densities=[params.number_density * (1.0 + e) for e in (-0.02, 0.0, 0.02)],
              eos_virial_pressures=pressures, eos_mean_kernel_densities=eos_densities,
              eos_particles=int(np.prod(eos_cells)), **extra),
        check("compressibility", "structure_factor_small_k_vs_wave_speed", s0_meas, s0, "1", tol_s,
              relative=True, k_um=[float(v) for v in ks], s_k=sk.tolist(), kernel_transform=wk.tolist(),
              s0_per_k=s0_from_k.tolist(), stderr=_block_stderr(s0_series[:, 0]),
              s0_from_input_eos=s0_eos, run_tau=t_run,
              particles_sk=n_s, dt=params.dt, seed=sim_s.seed),
    ]


def _pair_friction_decay_rate(x, params, density) -> float:
    """Predicted initial decay rate of a rigid rotation Ω ẑ in plain SDPD: dissipation
    Σ_pairs A w_ij |ẑ × r_ij|² Ω² over the rotational energy ½ Σ m r_⊥² Ω² (host, float64)."""
    from scipy.spatial import cKDTree

    h = params.cutoff
    pairs = cKDTree(x).query_pairs(h, output_type="ndarray")
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    F = smoothing_f_host(params.kernel, np.linalg.norm(d, axis=1), h)
    w = F / (density[pairs[:, 0]] * density[pairs[:, 1]])
    perp2 = d[:, 0] ** 2 + d[:, 1] ** 2
    rel = x - x.mean(0)
    inertia = params.mass * (rel[:, 0] ** 2 + rel[:, 1] ** 2).sum()
    return float(2.0 * (params.friction_a * w * perp2).sum() / (2.0 * inertia))


@register("spin-rotation")
def spin_rotation(device: str, quick: bool, **opts) -> list[Row]:
    """A free ball of fluid in rigid rotation v = Ω × r, ω = Ω (no pressure, no noise, open box).
    SDPD with spin: the friction bracket v_ij + ½ r_ij × (ω_i + ω_j) vanishes, the rotation persists
    and Σ (r × m v + I ω) is conserved. Plain SDPD damps it at the rate predicted from its pair sum."""
    base, _, _ = choose_parameters()
    radius = 3.0 if quick else 8.0
    box = 4.0 * radius + 4.0
    omega0 = 2.0
    rows, ratios = [], {}
    for spin_on in (True, False):
        params = dataclasses.replace(base, p0=0.0, b=0.0, thermal_noise=False, spin=spin_on)
        cells = int(round(box * params.number_density ** (1 / 3)))
        L = lattice_lengths((cells,) * 3, params.number_density)
        x = fluid_box_positions(L, params.number_density, np.random.default_rng(41))
        keep = np.linalg.norm(x - 0.5 * np.array(L), axis=1) < radius
        x = x[keep]
        rel = x - x.mean(0)
        v = omega0 * np.stack([-rel[:, 1], rel[:, 0], 0 * rel[:, 0]], -1)
        w = np.tile([0.0, 0.0, omega0 if spin_on else 0.0], (len(x), 1))
        model = make_model(np.zeros(len(x), np.int32), params.mass, params.inertia, L, (False, False, False),
                           device=device)
        state = make_state(x, v, w, device)
        sim = Simulation(model, state, params, device=device, seed=41)
        density = sim.state.particle_density.numpy().astype(np.float64)

        def angular_momentum():
            xs, vs, ws = (a.numpy().astype(np.float64) for a in (sim.state.particle_x, sim.state.particle_v,
                                                                  sim.state.particle_omega))
            c = xs - xs.mean(0)
            return params.mass * (c[:, 0] * vs[:, 1] - c[:, 1] * vs[:, 0]).sum() + params.inertia * ws[:, 2].sum()

        l0 = angular_momentum()
        rate = _pair_friction_decay_rate(x.astype(np.float64), params, density)
        ratios[spin_on] = (sim, l0, angular_momentum, rate)
    # the same duration for both: a quarter of the plain fluid's decay time, short enough for the
    # initial rate to hold (the rotation stops being rigid as plain SDPD damps it unevenly)
    steps = int(0.25 / (ratios[False][3] * base.dt))
    extra = dict(steps=steps, dt=base.dt, omega0=omega0, radius_um=radius)
    for spin_on, (sim, l0, lfun, rate) in ratios.items():
        sim.run(steps)
        ratio = lfun() / l0
        extra_p = dict(extra, particles=sim.model.particle_count)
        if spin_on:
            rows.append(check("spin-rotation", "angular_momentum_ratio_with_spin", ratio, 1.0, "1", 1e-3, **extra_p))
        else:
            rows.append(check("spin-rotation", "angular_momentum_ratio_plain_sdpd", ratio,
                              math.exp(-rate * steps * base.dt), "1", 0.05, relative=True,
                              predicted_decay_rate=rate, **extra_p))
    return rows
