"""Wall state and the three wall phases of ``Simulation.step`` (reflection, near-wall forces, drive),
plus device-side sampling of the flow field.

Method (``docs/walls.md``): walls are frozen SDPD particles with the structure of the bulk fluid
(:mod:`warpdld.builder`), fluid particles are reflected specularly at the solid surfaces, and two
adaptive forces act on fluid particles within one cutoff of a surface (Fedosov & Karniadakis, J.
Comput. Phys. 228, 1157 (2009)):

- shear force, per bin (surface patch × distance layer), tangential: F ← F + C (v_target − v̄), with
  v_target the local quadratic fit of the near-wall profile with its slip removed (no-slip);
- density force, per (surface, layer), normal: G ← G + C_ρ (n̄/n − 1), which flattens the near-wall
  number density that frozen walls and reflection disturb.

The drive: the constant body force along x of each replica (``Model.replica_body_force``), and a PI
controller of its y component that holds the mean fluid velocity along y at zero
(``flow.zero_lateral_flux``). Every quantity is reduced on the device in 64-bit fixed point and updated
by kernels gated on the device step counter, so the phases need no host synchronisation and can be
captured in CUDA graphs; results are reproducible from the seed.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from .analysis.flow import GridField
from .geometry import SolidGeometry
from .kernels import walls as kw


def device_arrays(obj) -> dict:
    """{attribute name: wp.array} of every device array ``obj`` holds."""
    return {k: v for k, v in vars(obj).items() if isinstance(v, wp.array)}


@dataclasses.dataclass(frozen=True)
class WallSettings:
    """Parameters of the wall method (defaults used by the builder; see ``docs/walls.md``).

    Attributes:
        patch_um: size of the surface patches of the shear bins [µm]; ≥ the cell gives one patch per
            surface (translation-invariant channels).
        inner_layers: distance layers over [0, cutoff) that get the adaptive shear force.
        density_layers: finer layers over [0, cutoff) of the density force (the near-wall structure
            varies on the scale of the particle spacing).
        reference_layers: further layers, of the same width, used only in the fit of the profile.
        min_samples: particle samples a bin needs in an update window to be used.
        sample_interval: steps between samples of the bins and the mean velocity; 0: the velocity
            decorrelation time 1/(friction rate).
        update_interval: steps between updates of the adaptive forces (one window); 0: twice the
            viscous response time of the near-wall layer, 2 r_c²ρ/η (shorter windows overshoot: the
            force acts through that lag).
        shear_gain: dimensionless gain g of the shear force, C = g η / (n Δ r_c) (Δ: layer width),
            about g × the correction that a static response would need.
        density_gain: dimensionless gain of the density force, C_ρ = g_ρ m c² / Δ.
        lateral_proportional: P of the lateral PI controller, relative to the plant gain.
        lateral_interval: steps between updates of the lateral force; 0: 1/50 of the slowest plate
            mode's time τ_p = h²ρ/(π²η), at least two velocity decorrelation times.
        match_wall_pressure: wall particles carry the fluid's mean pressure term ⟨p_i/d_i²⟩, updated
            every update_interval, instead of p(d0)/d0² = 0 (docs/walls.md, method 2: flattens the
            near-wall density of the full plate channel from 1.083 n to 0.973 n).
    """

    patch_um: float = 2.5
    inner_layers: int = 3
    density_layers: int = 8
    reference_layers: int = 3
    min_samples: int = 20
    sample_interval: int = 0
    update_interval: int = 0
    shear_gain: float = 0.2
    density_gain: float = 0.0
    lateral_proportional: float = 2.0
    lateral_interval: int = 0
    match_wall_pressure: bool = True


_VELOCITY_QUANTUM = 2.0**-24  # × thermal speed: exact sums of ~1e10 samples fit in int64
_LENGTH_QUANTUM = 2.0**-24  # µm
_PRESSURE_QUANTUM = 2.0**-24  # k_BT µm³ (p/d² ~ 1-100): 1e6 particles × 100 samples fit in int64
_WEIGHT_QUANTUM = 2.0**-8  # of the interpolation weight (≤ 1): weight × velocity in 2^-32 v_th, ~1e8 terms fit


class Walls:
    """Walls, near-wall forces and drive of one Simulation (all replicas).

    Args:
        geometry: the solids.
        params: ``warpdld.fluid.SDPDParams`` of the fluid.
        replica_count: replicas in the Model (bins, forces and drive exist per replica).
        body_force: F_x per fluid particle [k_BT/µm], one or one per replica (set in
            ``Model.replica_body_force`` by the builder;
            here it scales the lateral controller).
        mean_velocity_estimate: expected mean u_x [µm/τ] for that force (plant gain of the controller).
        zero_lateral_flux: run the lateral PI controller.
        settings: :class:`WallSettings`.
        device: Warp device.

    Attributes:
        surface_velocity: vec3 [3], velocity of the bottom plate, the top plate and the post [µm/τ] (the
            no-slip target; ∓plate_speed along x for the shear drive, else 0).
        wall_shear_force: vec3 [bins], adaptive tangential force per bin [k_BT/µm].
        wall_density_force: float [replicas × 3 × density_layers], adaptive normal force [k_BT/µm].
        wall_pressure_term: float [replicas], p/d² the wall particles carry [k_BT µm³] (the fluid's mean
            over the last window with ``match_wall_pressure``, else p(d0)/d0²).
        layer_density: float [same], number density of each layer in the last window [µm⁻³].
        reflections: int64 [2]: particles reflected so far, and those that needed a fallback projection.
        drive_mean_velocity: vec3 [replicas], mean fluid velocity of the last lateral window [µm/τ].
    """

    def __init__(self, geometry: SolidGeometry, params, replica_count: int, body_force: float,
                 mean_velocity_estimate: float, zero_lateral_flux: bool, settings: WallSettings, device,
                 plate_speed: float = 0.0):
        h = geometry.cell_um[2]
        rho = params.mass * params.number_density
        tau_p = h * h * rho / (math.pi**2 * params.eta)
        steps = lambda t: max(1, round(t / params.dt))  # noqa: E731
        settings = dataclasses.replace(
            settings, sample_interval=settings.sample_interval or steps(1.0 / params.friction_rate),
            update_interval=settings.update_interval or steps(2.0 * params.cutoff**2 * rho / params.eta),
            lateral_interval=settings.lateral_interval or steps(max(tau_p / 50.0, 2.0 / params.friction_rate)))
        self.geometry, self.params, self.settings = geometry, params, settings
        self.device = wp.get_device(device)
        self.replica_count = int(replica_count)
        self.solids = geometry.solids()
        self.box = geometry.box()
        self.zero_lateral_flux = bool(zero_lateral_flux)
        self.velocity_quantum = _VELOCITY_QUANTUM * math.sqrt(params.kT / params.mass)
        layer = params.cutoff / settings.inner_layers
        b = kw.WallBins()
        lx, ly, _ = geometry.cell_um
        dims = [max(1, int(round(L / settings.patch_um))) for L in (lx, ly, h)]
        b.patch_um = wp.vec3(lx / dims[0], ly / dims[1], h / dims[2])
        b.patch_dims = wp.vec3i(*dims)
        b.layer_um = layer
        b.inner_layers = settings.inner_layers
        b.layers = settings.inner_layers + settings.reference_layers
        b.min_count = settings.min_samples
        b.density_layer_um = params.cutoff / settings.density_layers
        b.density_layers = settings.density_layers
        self.bins = b
        self.patch_cells = dims[0] * dims[1] * dims[2]
        rs = self.replica_count * kw.SURFACE_COUNT
        n_bins = rs * self.patch_cells * b.layers
        dev = self.device
        self.wall_bin_sums = wp.zeros((n_bins, 5), dtype=wp.int64, device=dev)
        self.wall_shear_force = wp.zeros(n_bins, dtype=wp.vec3, device=dev)
        self.wall_density_counts = wp.zeros(rs * b.density_layers, dtype=wp.int64, device=dev)
        self.wall_density_force = wp.zeros(rs * b.density_layers, dtype=float, device=dev)
        self.layer_density = wp.zeros(rs * b.density_layers, dtype=float, device=dev)
        self.layer_volume = wp.array(self._layer_volumes(), dtype=float, device=dev)
        self.samples = wp.zeros(1, dtype=wp.int64, device=dev)
        # the flags of the window updates' conditional nodes, set every step (not state: a dict keeps
        # them out of device_arrays and the checkpoint)
        self._due = {k: wp.zeros(1, dtype=wp.int32, device=dev) for k in ("update", "lateral")}
        self.reflections = wp.zeros(2, dtype=wp.int64, device=dev)
        self._inside = wp.zeros(1, dtype=wp.int64, device=dev)
        self.drive_sums = wp.zeros((self.replica_count, 4), dtype=wp.int64, device=dev)
        self.drive_integral = wp.zeros(self.replica_count, dtype=float, device=dev)
        self.drive_mean_velocity = wp.zeros(self.replica_count, dtype=wp.vec3, device=dev)
        self.pressure_sums = wp.zeros((self.replica_count, 2), dtype=wp.int64, device=dev)
        # no-slip target at each surface: the plates of the shear drive move at ∓plate_speed along x
        surface_velocity = np.zeros((kw.SURFACE_COUNT, 3), np.float32)
        surface_velocity[0, 0], surface_velocity[1, 0] = -plate_speed, plate_speed
        self.plate_speed = float(plate_speed)
        self.surface_velocity = wp.array(surface_velocity, dtype=wp.vec3, device=dev)
        # p(d0)/d0² until (unless) matched to the fluid's mean
        self.wall_pressure_term = wp.full(self.replica_count, params.reference_pressure_term, dtype=float,
                                          device=dev)
        self.shear_gain = settings.shear_gain * params.eta / (params.number_density * layer * params.cutoff)
        self.density_gain = settings.density_gain * params.mass * params.sound_speed**2 / b.density_layer_um
        self.replica_density_gain = wp.full(self.replica_count, self.density_gain, dtype=float, device=dev)
        # lateral PI, gains relative to the plant gain K = ⟨u_x⟩/F_x (lateral response taken equal to
        # the axial one): twice the critical damping of the slowest plate mode τ_p = h²ρ/(π²η) once
        # the proportional part has sped it up by (1 + P); the faster modes make the critical gain
        # overshoot by ~15 %
        force = np.broadcast_to(np.asarray(body_force, np.float64), (self.replica_count,))
        mean = np.broadcast_to(np.asarray(mean_velocity_estimate, np.float64), (self.replica_count,))
        self.inverse_plant_gain = force / np.maximum(mean, 1e-30)  # per replica
        window = settings.lateral_interval * params.dt
        self.lateral_integral_gain = (1.0 + settings.lateral_proportional) ** 2 * window / (8.0 * tau_p)
        self.lateral_gains = wp.array(np.stack([settings.lateral_proportional * self.inverse_plant_gain,
                                                self.lateral_integral_gain * self.inverse_plant_gain], 1),
                                      dtype=wp.vec2, device=dev)

    def _layer_volumes(self) -> np.ndarray:
        """Volume [µm³] of each (surface, density layer), by counting grid points of the fluid (two per
        layer width)."""
        spacing = 0.5 * self.bins.density_layer_um
        lx, ly, h = self.geometry.cell_um
        dims = wp.vec3i(int(math.ceil(lx / spacing)), int(math.ceil(ly / spacing)), int(math.ceil(h / spacing)))
        counts = wp.zeros(kw.SURFACE_COUNT * self.bins.density_layers, dtype=wp.int64, device=self.device)
        wp.launch(kw.accumulate_layer_volume, dims[0] * dims[1] * dims[2],
                  inputs=[wp.vec3(0.0, 0.0, 0.0), spacing, dims, self.solids, self.bins.density_layer_um,
                          self.bins.density_layers], outputs=[counts], device=self.device)
        return counts.numpy().astype(np.float64) * spacing**3

    # ---- the three phases called by Simulation.step -----------------------------------------------
    def reflect_at_walls(self, sim):
        """After the position update: no moving particle stays inside a solid."""
        m, s = sim.model, sim.state
        wp.launch(kw.reflect_at_surfaces, m.particle_count,
                  inputs=[m.particle_type, m.particle_replica, m.replica_active, self.solids, m.box],
                  outputs=[s.particle_x, s.particle_v, self.reflections], device=self.device)

    def apply_wall_forces(self, sim):
        """After the pair forces: add the adaptive shear and density forces to particle_f."""
        m, s = sim.model, sim.state
        wp.launch(kw.apply_wall_forces, m.particle_count,
                  inputs=[s.particle_x, m.particle_type, m.particle_replica, m.replica_active, self.solids, self.bins,
                          m.box, self.wall_shear_force, self.wall_density_force],
                  outputs=[s.particle_f], device=self.device)

    def update_drive(self, sim):
        """End of the step: sample the bins and the mean velocity; update the adaptive forces and the
        lateral drive when due, each group in a conditional node (``wp.capture_if`` on a flag the
        first launch sets on the device), so that the steps between updates launch none of the
        update kernels (five launches of ~7 µs each on an H100, session 25's profile). The sums and
        the updates touch separate arrays, so the accumulations all come first."""
        m, s, st = sim.model, sim.state, self.settings
        n, dev, counter = m.particle_count, self.device, s.step_counter
        vq, lq = self.velocity_quantum, _LENGTH_QUANTUM
        wp.launch(kw.count_samples_and_flag_updates, 1,
                  inputs=[counter, st.sample_interval, st.update_interval, st.lateral_interval],
                  outputs=[self.samples, self._due["update"], self._due["lateral"]], device=dev)
        wp.launch(kw.accumulate_wall_bins, n,
                  inputs=[s.particle_x, s.particle_v, m.particle_type, m.particle_replica, m.replica_active,
                          self.solids, self.bins, m.box, vq, lq, counter, st.sample_interval],
                  outputs=[self.wall_bin_sums, self.wall_density_counts], device=dev)
        if st.match_wall_pressure:
            wp.launch_tiled(kw.accumulate_fluid_pressure, dim=[kw.sum_blocks(n)],
                            inputs=[sim.pressure_terms, m.particle_type, m.particle_replica, m.replica_active,
                                    _PRESSURE_QUANTUM, counter, st.sample_interval], outputs=[self.pressure_sums],
                            block_dim=kw.SUM_BLOCK, device=dev)
        if self.zero_lateral_flux:
            wp.launch_tiled(kw.accumulate_replica_velocity, dim=[kw.sum_blocks(n)],
                            inputs=[s.particle_v, m.particle_type, m.particle_replica, m.replica_active, vq, counter,
                                    st.sample_interval],
                            outputs=[self.drive_sums], block_dim=kw.SUM_BLOCK, device=dev)
        wp.capture_if(self._due["update"], on_true=lambda: self._update_wall_forces(sim))
        if self.zero_lateral_flux:
            wp.capture_if(self._due["lateral"], on_true=lambda: self._update_lateral_force(sim))

    def _update_wall_forces(self, sim):
        """The adaptive density and shear forces and the walls' pressure term from the window's sums
        (each kernel checks ``is_due`` itself too)."""
        m, st, dev, counter = sim.model, self.settings, self.device, sim.state.step_counter
        vq, lq = self.velocity_quantum, _LENGTH_QUANTUM
        rs = self.replica_count * kw.SURFACE_COUNT
        wp.launch(kw.update_density_forces, rs * self.bins.density_layers,
                  inputs=[self.bins, self.layer_volume, self.samples, self.params.number_density,
                          self.replica_density_gain, m.replica_active, counter, st.update_interval],
                  outputs=[self.wall_density_counts, self.wall_density_force, self.layer_density], device=dev)
        wp.launch(kw.update_shear_forces, rs * self.patch_cells,
                  inputs=[self.bins, self.surface_velocity, self.shear_gain, vq, lq, m.replica_active, counter,
                          st.update_interval],
                  outputs=[self.wall_bin_sums, self.wall_shear_force], device=dev)
        wp.launch(kw.reset_samples, 1, inputs=[counter, st.update_interval], outputs=[self.samples], device=dev)
        if st.match_wall_pressure:
            wp.launch(kw.update_wall_pressure, self.replica_count,
                      inputs=[_PRESSURE_QUANTUM, m.replica_active, counter, st.update_interval],
                      outputs=[self.pressure_sums, self.wall_pressure_term], device=dev)

    def _update_lateral_force(self, sim):
        """PI step of the lateral body force from the window's mean velocity."""
        wp.launch(kw.update_lateral_force, self.replica_count,
                  inputs=[self.velocity_quantum, self.lateral_gains, sim.model.replica_active, sim.state.step_counter,
                          self.settings.lateral_interval],
                  outputs=[self.drive_sums, self.drive_integral, self.drive_mean_velocity,
                           sim.model.replica_body_force], device=self.device)

    def gap_sampler(self, interval: int, start_step: int = 0, points_across: int = 50, points_height: int = 20,
                    radius: float = 0.0) -> "FlowSampler":
        """Sampler of the DLD gap on the plane x = λ/2 (``dld``): velocity interpolated at points across
        the gap (from the post's top surface) × over the height, within ``radius`` [µm] (default the
        fluid's particle spacing n^(-1/3)); for :func:`warpdld.analysis.flow.gap_profile`."""
        x, y_post, y_next = self.geometry.gap_um()
        h = self.geometry.cell_um[2]
        radius = radius or self.params.number_density ** (-1.0 / 3.0)
        return FlowSampler(self, (x - 0.5 * radius, y_post, 0.0),
                           (radius, (y_next - y_post) / points_across, h / points_height),
                           (1, points_across, points_height), interval, start_step, radius=radius)

    # ---- checkpoints ------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Host copies of every device array: controllers, adaptive forces, window sums and counters
        alike, so that a resume continues mid-window exactly as the uninterrupted run would."""
        return {k: v.numpy().copy() for k, v in device_arrays(self).items()}

    def load_state_dict(self, d: dict):
        for k, a in device_arrays(self).items():
            a.assign(d[k])

    # ---- host-side reports ------------------------------------------------------------------------
    def count_inside(self, sim) -> int:
        """Moving particles inside a solid now (host sync; 0 after every step by construction)."""
        self._inside.zero_()
        m = sim.model
        wp.launch(kw.count_inside_solids, m.particle_count, inputs=[sim.state.particle_x, m.particle_type,
                                                                m.particle_replica, self.solids, m.box],
                  outputs=[self._inside], device=self.device)
        return int(self._inside.numpy()[0])

    def report(self, sim) -> dict:
        """Counters and controller state (host sync): reflections, fallbacks, particles inside now, the
        lateral body force and mean velocity per replica, near-wall layer densities relative to n, and
        the Verlet-list builds so far."""
        refl = self.reflections.numpy()
        dens = self.layer_density.numpy().reshape(self.replica_count, kw.SURFACE_COUNT, -1)
        return {"reflections": int(refl[0]), "reflection_fallbacks": int(refl[1]),
                "inside_now": self.count_inside(sim),
                "lateral_force": sim.model.replica_body_force.numpy()[:, 1].tolist(),
                "mean_velocity": self.drive_mean_velocity.numpy().tolist(),
                "layer_density_ratio": (dens / self.params.number_density).tolist(),
                "wall_pressure_term": self.wall_pressure_term.numpy().tolist(),
                "list_builds": sim.neighbours.builds}


class FlowSampler:
    """Time average of the fluid velocity and density on a grid, accumulated on the device.

    Binned (default): per bin the fluid particles' count and mean velocity. Interpolated
    (``radius`` > 0): the velocity at the grid points (bin centres) by kernel interpolation over fluid and
    wall particles within ``radius``; ``count`` then holds the mean interpolation weight (not a density).

    A Simulation samples it at the end of each step once given it (``Simulation.add_sampler``).

    Args:
        walls: the Walls of the simulation (replica count, velocity quantum, device).
        lower_um: lower corner of the grid [µm], shape [3]; along y it may start anywhere (periodic).
        bin_um: bin size [µm], shape [3].
        dims: bins per axis (x must stay inside [0, Lx)).
        interval: steps between samples.
        start_step: first step sampled (earlier steps are skipped, e.g. while the flow develops).
        radius: interpolation radius [µm]; 0 for bins.
    """

    def __init__(self, walls: Walls, lower_um, bin_um, dims, interval: int, start_step: int = 0,
                 radius: float = 0.0):
        self.walls, self.interval, self.start_step = walls, int(interval), int(start_step)
        self.radius = float(radius)
        self.lower = np.asarray(lower_um, np.float64)
        self.bin = np.asarray(bin_um, np.float64)
        self.dims = tuple(int(d) for d in dims)
        self.sums = wp.zeros((walls.replica_count * int(np.prod(self.dims)), 4), dtype=wp.int64, device=walls.device)
        self.samples = wp.zeros(1, dtype=wp.int64, device=walls.device)

    def accumulate(self, sim):
        m, s, dev = sim.model, sim.state, self.walls.device
        wp.launch(kw.count_samples, 1, inputs=[s.step_counter, self.interval, self.start_step],
                  outputs=[self.samples], device=dev)
        if self.radius > 0.0:
            wp.launch(kw.accumulate_interpolated_grid, m.particle_count,
                      inputs=[s.particle_x, s.particle_v, m.particle_type, m.particle_replica, m.box,
                              wp.vec3(*self.lower), wp.vec3(*self.bin), wp.vec3i(*self.dims), self.radius,
                              self.walls.velocity_quantum, _WEIGHT_QUANTUM, s.step_counter, self.interval,
                              self.start_step],
                      outputs=[self.sums], device=dev)
            return
        wp.launch(kw.accumulate_grid, m.particle_count,
                  inputs=[s.particle_x, s.particle_v, m.particle_type, m.particle_replica, m.box,
                          wp.vec3(*self.lower), wp.vec3(*self.bin), wp.vec3i(*self.dims),
                          self.walls.velocity_quantum, s.step_counter, self.interval, self.start_step],
                  outputs=[self.sums], device=dev)

    def state_dict(self) -> dict:
        """The sums, the sample count and the first step sampled (host copies)."""
        return {"sums": self.sums.numpy().copy(), "samples": self.samples.numpy().copy(),
                "start_step": np.array([self.start_step], np.int64)}

    def load_state_dict(self, d: dict):
        self.sums.assign(d["sums"])
        self.samples.assign(d["samples"])
        self.start_step = int(np.asarray(d["start_step"]).reshape(-1)[0])

    def raw(self) -> tuple[np.ndarray, int]:
        """(sums int64 [replicas × bins, 4], samples) so far (host sync); differences of two raws are the
        sums of the window between them (block averages)."""
        return self.sums.numpy().copy(), int(self.samples.numpy()[0])

    def field(self, replica: int = 0, raw: tuple[np.ndarray, int] | None = None) -> GridField:
        """The average of ``raw`` (default: everything sampled so far)."""
        sums, samples = self.raw() if raw is None else raw
        k = int(np.prod(self.dims))
        sums = sums[replica * k:(replica + 1) * k].reshape(*self.dims, 4)
        count = sums[..., 3].astype(np.float64)
        vel = sums[..., :3].astype(np.float64) * self.walls.velocity_quantum / np.maximum(count, 1.0)[..., None]
        if self.radius > 0.0:
            count = count * _WEIGHT_QUANTUM
        return GridField(self.lower.copy(), self.bin.copy(), count / max(samples, 1), vel, samples)
