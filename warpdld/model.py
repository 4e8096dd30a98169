"""Model (static per-particle and per-replica arrays) and State (what changes every step).

All arrays live on one Warp device; vec3 arrays have shape [particle_count]. Sim units: µm, k_BT, τ.
Cell reordering (``Simulation``) permutes every per-particle array of both, Model included;
``particle_id`` keeps each particle's original index (it keys the pair noise and the output order).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from warpdld.kernels.neighbours import Box, make_box
from warpdld.kernels.particle_types import FLUID_OUTER

MODEL_PARTICLE_ARRAYS = ("particle_type", "particle_mass", "particle_inertia", "particle_replica",
                         "particle_id")
# what a run changes in the Model: the particle arrays (permuted into cell order at rebuilds) and the
# body force (its y component is the lateral drive's controller output)
MODEL_MUTABLE_ARRAYS = MODEL_PARTICLE_ARRAYS + ("replica_body_force", "replica_active")
STATE_PARTICLE_ARRAYS = ("particle_x", "particle_v", "particle_omega", "particle_f", "particle_torque",
                         "particle_density")


@dataclasses.dataclass
class Model:
    """Static description of the particles and the box.

    Attributes:
        box: periodic/bounded box with DLD row shift (``kernels.neighbours.Box``).
        box_lengths: (Lx, Ly, Lz) [µm]. box_periodic: per-axis flags. box_shift: row shift Δλ [µm].
        particle_type: int32 [particle_count], ``kernels.particle_types`` codes.
        particle_mass: float32 [particle_count], m [k_BT τ²/µm²].
        particle_inertia: float32 [particle_count], moment of inertia I [k_BT τ²].
        particle_replica: int32 [particle_count], index into the per-replica arrays.
        particle_id: int32 [particle_count], original index within its replica (persistent across
            reordering; keys the pair noise with the replica's seed).
        replica_body_force: vec3 [replica_count], constant body force per particle [k_BT/µm].
        replica_body_force_flip: int32 [replica_count], 1: force reversed for y ≥ Ly/2 (reverse
            Poiseuille drive), 0: uniform.
        replica_active: int32 [replica_count], 1; 0 freezes a replica (a batch's decided one): its
            particles are no longer integrated, bounced or given forces.
        replica_shifts: (Δλ [µm],) per replica when they differ (a batch; ``box.replica_shift`` on the
            device), else empty: every replica has ``box_shift``.
    """

    box: Box
    box_lengths: tuple
    box_periodic: tuple
    box_shift: float
    particle_type: wp.array
    particle_mass: wp.array
    particle_inertia: wp.array
    particle_replica: wp.array
    particle_id: wp.array
    replica_body_force: wp.array
    replica_body_force_flip: wp.array
    replica_active: wp.array = None
    replica_shifts: tuple = ()

    def __post_init__(self):
        if self.replica_active is None:
            self.replica_active = wp.ones(self.replica_body_force.shape[0], dtype=wp.int32,
                                          device=self.replica_body_force.device)

    def shift_of(self, replica: int) -> float:
        """Row shift Δλ [µm] of one replica (a batch's replicas may differ in it)."""
        return float(self.replica_shifts[replica]) if self.replica_shifts else self.box_shift

    @property
    def particle_count(self) -> int:
        return self.particle_type.shape[0]

    @property
    def replica_count(self) -> int:
        return self.replica_body_force.shape[0]

    @property
    def device(self):
        return self.particle_type.device

    def set_body_force(self, force, replica: int = 0, flip: bool | None = None):
        """Set the body force of one replica [k_BT/µm per particle] (and optionally its flip flag)."""
        f = self.replica_body_force.numpy()
        f[replica] = force
        self.replica_body_force.assign(f)
        if flip is not None:
            g = self.replica_body_force_flip.numpy()
            g[replica] = 1 if flip else 0
            self.replica_body_force_flip.assign(g)


@dataclasses.dataclass
class State:
    """Per-step state.

    Attributes:
        particle_x: vec3 [particle_count], positions [µm], wrapped into the box.
        particle_v: vec3 [particle_count], velocities [µm/τ].
        particle_omega: vec3 [particle_count], spins [rad/τ].
        particle_f: vec3 [particle_count], pair force of the last force pass [k_BT/µm].
        particle_torque: vec3 [particle_count], pair torque of the last force pass [k_BT].
        particle_density: float32 [particle_count], kernel number density d [µm⁻³].
        step_counter: int32 [1], steps done (on device: read by the noise inside captured graphs).
    """

    particle_x: wp.array
    particle_v: wp.array
    particle_omega: wp.array
    particle_f: wp.array
    particle_torque: wp.array
    particle_density: wp.array
    step_counter: wp.array

    @property
    def step(self) -> int:
        return int(self.step_counter.numpy()[0])

    def to_numpy(self) -> dict:
        d = {k: getattr(self, k).numpy().copy() for k in STATE_PARTICLE_ARRAYS}
        d["step_counter"] = self.step_counter.numpy().copy()
        return d

    @classmethod
    def from_numpy(cls, data: dict, device) -> "State":
        kw = {k: wp.array(data[k], dtype=wp.vec3 if data[k].ndim == 2 else wp.float32, device=device)
              for k in STATE_PARTICLE_ARRAYS}
        kw["step_counter"] = wp.array(data["step_counter"], dtype=wp.int32, device=device)
        return cls(**kw)

    def assign(self, data: dict):
        """Overwrite in place (keeps the arrays, so captured CUDA graphs stay valid)."""
        for k in STATE_PARTICLE_ARRAYS + ("step_counter",):
            getattr(self, k).assign(data[k])


def make_model(particle_type, particle_mass, particle_inertia, lengths, periodic=(True, True, True),
               shift: float = 0.0, particle_replica=None, replica_count: int = 1, device="cpu") -> Model:
    n = len(particle_type)
    rep = np.zeros(n, np.int32) if particle_replica is None else np.asarray(particle_replica, np.int32)
    arr = lambda a, t: wp.array(np.asarray(a), dtype=t, device=device)
    return Model(make_box(lengths, periodic, shift), tuple(float(v) for v in lengths),
                 tuple(bool(p) for p in periodic), float(shift),
                 arr(np.asarray(particle_type, np.int32), wp.int32),
                 arr(np.broadcast_to(np.float32(particle_mass), (n,)).astype(np.float32), wp.float32),
                 arr(np.broadcast_to(np.float32(particle_inertia), (n,)).astype(np.float32), wp.float32),
                 arr(rep, wp.int32), arr(np.arange(n, dtype=np.int32), wp.int32),
                 wp.zeros(replica_count, dtype=wp.vec3, device=device),
                 wp.zeros(replica_count, dtype=wp.int32, device=device))


def make_state(x, v, omega, device="cpu") -> State:
    n = len(x)
    vec = lambda a: wp.array(np.asarray(a, np.float32).reshape(n, 3), dtype=wp.vec3, device=device)
    return State(vec(x), vec(v), vec(omega), wp.zeros(n, dtype=wp.vec3, device=device),
                 wp.zeros(n, dtype=wp.vec3, device=device), wp.zeros(n, dtype=wp.float32, device=device),
                 wp.zeros(1, dtype=wp.int32, device=device))


def lattice_lengths(cells, number_density: float) -> tuple:
    """Box lengths [µm] holding ``cells`` simple-cubic lattice cells of spacing n^(-1/3) per axis."""
    a = number_density ** (-1.0 / 3.0)
    return tuple(float(c) * a for c in cells)


def fluid_box_positions(lengths, number_density: float, rng: np.random.Generator, jitter: float = 0.1):
    """Positions [µm] on the simple-cubic lattice with round(L n^(1/3)) sites per axis, jittered by
    ``jitter`` spacings. Every site is used (no vacancies): the kernel density starts uniform, so
    no pressure waves are launched; the number density is N/V, equal to n when the lengths are
    multiples of n^(-1/3) (``lattice_lengths``)."""
    L = np.asarray(lengths, float)
    m = np.maximum(1, np.round(L * number_density ** (1.0 / 3.0))).astype(int)
    a = L / m
    sites = np.stack(np.meshgrid(*[np.arange(k) for k in m], indexing="ij"), -1).reshape(-1, 3)
    x = (sites + 0.5 + rng.uniform(-jitter, jitter, sites.shape)) * a
    return np.mod(x, L)


def make_fluid_box(lengths, params, device="cpu", seed: int = 0, periodic=(True, True, True),
                   shift: float = 0.0, velocity=None):
    """(Model, State) of a box of FLUID_OUTER particles at ``params.number_density``.

    Velocities are Maxwell–Boltzmann at params.kT with zero total momentum (plus ``velocity(x)``,
    a callable giving a mean flow [µm/τ], if given); spins are Maxwell at kT/I when params.spin,
    else zero.
    """
    rng = np.random.default_rng(seed)
    x = fluid_box_positions(lengths, params.number_density, rng)
    n = len(x)
    v = rng.normal(0.0, np.sqrt(params.kT / params.mass), (n, 3))
    v -= v.mean(axis=0)
    if velocity is not None:
        v += velocity(x)
    omega = rng.normal(0.0, np.sqrt(params.kT / params.inertia), (n, 3)) if params.spin else np.zeros((n, 3))
    model = make_model(np.full(n, FLUID_OUTER, np.int32), params.mass, params.inertia, lengths, periodic,
                       shift, device=device)
    return model, make_state(x, v, omega, device)
