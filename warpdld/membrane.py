"""RBC membrane model of Fedosov, Caswell & Karniadakis, Biophys. J. 98, 2215 (2010), as used in the
paper (Table I): WLC-POW network with a stress-free oblate shape, Juelicher bending with spontaneous
curvature, global-area, local-area and volume constraints, optional membrane viscosity with thermal
bond noise.

Layers:

* ``MembraneParameters``: frozen, physical units, defaults = Table I; ``with_shear_modulus`` and
  ``for_capillary_number`` implement the paper's Ca rule (kappa, ka, kd, kv scale with mu, Gamma fixed).
* ``SimMembraneParameters``: the same in simulation units (length µm, energy k_BT; time from a
  ``UnitSystem``), with the spring constants from the linear analysis (``wlc_spring_constant``).
* ``MembraneModel``: device arrays for ``cell_count`` copies of one mesh and the launchers of the
  Warp kernels in ``warpdld.kernels.membrane_*``. Membrane vertices occupy
  ``particle_x[vertex_offset : vertex_offset + cell_count * n]`` of a larger particle array, cell c's
  vertex i at ``vertex_offset + c n + i``.

Bending convention: E_b = (kappa/2) closed-integral (C1 + C2 - C0)^2 dA = 2 kappa closed-integral (H - C0/2)^2 dA,
the Helfrich form with C0 the spontaneous *total* curvature (not (H - C0)^2). The paper gives
c0 = C0 D_r/2 with D_r = sqrt(A/pi), i.e. C0 normalised by the radius R_A = sqrt(A/4 pi) of the sphere
of equal area, which is the normalisation of Seifert, Berndl & Lipowsky (1991) and Lim, Wortis &
Mukhopadhyay (2002), who both write (C1 + C2 - C0)^2. Sign: ``spontaneous_curvature`` counts
curvature positive where the surface bends towards its outward normal (a sphere has C1 = C2 = -1/R),
so c0 > 0 favours concave regions; the kernels use the opposite sign (H = +1/R on a sphere), hence
``SimMembraneParameters.spontaneous_curvature = -c0 / R_A``. Evidence (docs/membrane.md): with this
choice the relaxed cell has the paper's semi-axes within 1 %; the opposite sign gives c 5.7 % too
small and (H - C0)^2 (c0 counted as a mean curvature) misses c by 4-8 %.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import warp as wp

from .errors import InputError
from .kernels.membrane_moduli import moduli_row
from .rbc_mesh import RBCMesh, build_topology
from .units import K_B, UnitSystem

# Temperature at which Table I is self-consistent: Gamma = mu D_r^2 / kappa = 681.5 with
# mu = 4.67 µN/m, A = 132.9 µm² and kappa = 70 k_BT holds for T = 300 K.
TABLE_I_TEMPERATURE_K = 300.0
TABLE_I_AREA_UM2 = 132.9
TABLE_I_VOLUME_UM3 = 90.21


def effective_diameter(area_um2: float) -> float:
    """D_r = sqrt(A/pi) [µm] (paper, section II.A)."""
    return math.sqrt(area_um2 / math.pi)


def wlc_balance_factor(x0: float) -> float:
    """w(x0) = x0 (4 x0^2 - 9 x0 + 6) / (4 (1 - x0)^2): WLC tension at x0 in units of k_s."""
    return x0 * (4.0 * x0 * x0 - 9.0 * x0 + 6.0) / (4.0 * (1.0 - x0) ** 2)


def wlc_modulus_factor(x0: float, m: float) -> float:
    """B(x0, m) with mu0 = (sqrt(3)/4) (k_s / l0) B for force-balanced WLC-POW bonds.

    From Fedosov et al. (2010), mu0 = sqrt(3) k_BT/(4 p l_max x0) [x0/(2(1-x0)^3) - 1/(4(1-x0)^2) + 1/4]
    + sqrt(3) k_p (m+1)/(4 l0^(m+1)), with l_max x0 = l0 and k_p = k_s l0^m w(x0).
    """
    return (x0 / (2.0 * (1.0 - x0) ** 3) - 1.0 / (4.0 * (1.0 - x0) ** 2) + 0.25
            + (m + 1.0) * wlc_balance_factor(x0))


def wlc_spring_constant(shear_modulus: float, mean_length0: float, x0: float, m: float) -> float:
    """k_s = k_BT/p [energy/length] that gives the network shear modulus ``shear_modulus``.

    Args:
        shear_modulus: mu0 [energy/length^2].
        mean_length0: mean stress-free bond length l0 [length].
    """
    return 4.0 * mean_length0 * shear_modulus / (math.sqrt(3.0) * wlc_modulus_factor(x0, m))


@dataclasses.dataclass(frozen=True)
class MembraneParameters:
    """Membrane mechanics in physical units. Defaults: Table I of the paper and Fedosov (2010).

    Attributes:
        shear_modulus: mu [µN/m].
        bending_rigidity: kappa [k_BT].
        spontaneous_curvature: c0 = C0 D_r/2 [-], C0 the spontaneous total curvature, > 0 favouring
            concave regions (sign convention in the module docstring).
        x0: l0/l_max of every bond [-] (Fedosov: l_max/l0 = 2.2).
        pow_exponent: m of the repulsive POW term [-].
        area_modulus_global: k_a [µN/m].
        area_modulus_local: k_d [µN/m].
        volume_modulus: k_v [µN/m per µm = J/m³].
        membrane_viscosity: eta_m = sqrt(3) gamma_T + sqrt(3) gamma_C / 4 [Pa·s·m]; 0 switches
            the dissipative and random bond forces off.
        gamma_ratio: gamma_C / gamma_T [-] (Fedosov's choice 1/3; must be >= 1/3 for the noise).
    """

    shear_modulus: float = 4.67
    bending_rigidity: float = 70.0
    spontaneous_curvature: float = 3.0
    x0: float = 1.0 / 2.2
    pow_exponent: float = 2.0
    # ka, kd, kv: "large enough to keep area and volume within 5 %" (paper); our choice, ratios to mu
    # ka/mu = 53.5, kd/mu = 1.07, kv R_A/mu = 174, is in the range of Fedosov's sets.
    area_modulus_global: float = 250.0
    area_modulus_local: float = 5.0
    volume_modulus: float = 250.0
    membrane_viscosity: float = 0.0
    gamma_ratio: float = 1.0 / 3.0

    def __post_init__(self):
        positive = ("shear_modulus", "bending_rigidity", "area_modulus_global", "volume_modulus")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"membrane.{name}", value, "a finite number > 0")
        for name in ("area_modulus_local", "membrane_viscosity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"membrane.{name}", value, "a finite number >= 0")
        if not 0.0 < self.x0 < 1.0:
            raise InputError("membrane.x0", self.x0, "0 < x0 < 1 (l0/l_max)")
        if not self.pow_exponent > 1.0:
            raise InputError("membrane.pow_exponent", self.pow_exponent, "m > 1")
        if not math.isfinite(self.spontaneous_curvature):
            raise InputError("membrane.spontaneous_curvature", self.spontaneous_curvature, "a finite number")
        if not self.gamma_ratio >= 1.0 / 3.0:
            raise InputError("membrane.gamma_ratio", self.gamma_ratio,
                             ">= 1/3 (gamma_T <= 3 gamma_C, needed by the random force)")

    def fvk_number(self, area_um2: float = TABLE_I_AREA_UM2,
                   temperature_K: float = TABLE_I_TEMPERATURE_K) -> float:
        """Foeppl-von-Karman number Gamma = mu D_r^2 / kappa [-]."""
        d_r = effective_diameter(area_um2) * 1e-6
        return self.shear_modulus * 1e-6 * d_r**2 / (self.bending_rigidity * K_B * temperature_K)

    def with_shear_modulus(self, shear_modulus: float) -> "MembraneParameters":
        """Same cell with shear modulus mu [µN/m]; kappa, k_a, k_d, k_v scale with it (Gamma fixed)."""
        if not (math.isfinite(shear_modulus) and shear_modulus > 0.0):
            raise InputError("membrane.shear_modulus", shear_modulus, "a finite number > 0 [µN/m]")
        s = shear_modulus / self.shear_modulus
        return dataclasses.replace(self, shear_modulus=shear_modulus, bending_rigidity=s * self.bending_rigidity,
                                   area_modulus_global=s * self.area_modulus_global,
                                   area_modulus_local=s * self.area_modulus_local,
                                   volume_modulus=s * self.volume_modulus)

    def for_capillary_number(self, capillary_number: float, shear_rate_per_s: float, viscosity_Pas: float,
                             area_um2: float = TABLE_I_AREA_UM2) -> "MembraneParameters":
        """The paper's Ca rule: mu = gamma_dot eta D_r / Ca, other moduli scaled with mu (Gamma fixed)."""
        if not (math.isfinite(capillary_number) and capillary_number > 0.0):
            raise InputError("membrane.capillary_number", capillary_number, "a finite number > 0")
        mu = shear_rate_per_s * viscosity_Pas * effective_diameter(area_um2) * 1e-6 / capillary_number
        return self.with_shear_modulus(mu * 1e6)

    def to_sim(self, units: UnitSystem, mean_length0_um: float,
               area_um2: float = TABLE_I_AREA_UM2) -> "SimMembraneParameters":
        """Simulation-unit parameters; ``units`` must have length 1 µm and energy k_BT.

        Args:
            mean_length0_um: mean stress-free bond length [µm], sets k_s through the linear analysis.
            area_um2: cell area A0 [µm²], sets C0 = c0 / (D_r/2).
        """
        if not math.isclose(units.length_m, 1e-6):
            raise InputError("units.length_m", units.length_m, "1e-6 (simulation length unit 1 µm)")
        tension = units.tension_N_m  # k_BT/µm² in N/m
        mu = self.shear_modulus * 1e-6 / tension
        gamma_t = self.membrane_viscosity / (math.sqrt(3.0) * (1.0 + self.gamma_ratio / 4.0))
        gamma_unit = units.energy_J * units.time_s / units.length_m**2  # N·s/m
        return SimMembraneParameters(
            ks=wlc_spring_constant(mu, mean_length0_um, self.x0, self.pow_exponent),
            x0=self.x0, m=self.pow_exponent, shear_modulus=mu, kappa=self.bending_rigidity,
            spontaneous_curvature=-self.spontaneous_curvature / (0.5 * effective_diameter(area_um2)),
            ka=self.area_modulus_global * 1e-6 / tension, kd=self.area_modulus_local * 1e-6 / tension,
            kv=self.volume_modulus / tension * units.length_m,  # J/m³ -> k_BT/µm³
            gamma_t=gamma_t / gamma_unit, gamma_c=self.gamma_ratio * gamma_t / gamma_unit, kT=1.0)


@dataclasses.dataclass(frozen=True)
class SimMembraneParameters:
    """Membrane parameters in simulation units (µm, k_BT, scene time unit).

    Attributes:
        ks: k_BT/p [k_BT/µm]; x0 [-]; m [-]; shear_modulus: mu0 [k_BT/µm²] (for reference).
        kappa: bending rigidity [k_BT]; spontaneous_curvature: C0 [1/µm], total curvature in the
            kernels' sign (a sphere of radius R has C1 + C2 = +2/R).
        ka, kd: [k_BT/µm²]; kv: [k_BT/µm³]; gamma_t, gamma_c: [k_BT·time/µm²]; kT: 1.
    """

    ks: float
    x0: float
    m: float
    shear_modulus: float
    kappa: float
    spontaneous_curvature: float
    ka: float
    kd: float
    kv: float
    gamma_t: float
    gamma_c: float
    kT: float = 1.0


MEMBRANE_TERMS = ("wlc", "bending", "area_volume", "viscosity")
#: Inner membrane step as a fraction of the velocity-Verlet limit 2/ω_max (ω h <= 1: the fastest
#: mode's energy error stays a few per cent; see tests/test_membrane_respa.py).
MEMBRANE_DT_SAFETY = 0.5


class MembraneModel:
    """Device arrays of ``cell_count`` copies of one membrane mesh, and launchers of its force terms.

    Rest state: bond lengths and triangle areas of ``mesh.stress_free``; target area and volume per
    cell ``area0`` [µm²] and ``volume0`` [µm³] (default: those of ``mesh.vertices``). ``params``: one
    ``SimMembraneParameters`` for every cell, or a sequence of ``cell_count`` of them (cells of one
    launch may differ, e.g. in Ca); the kernels read them per cell from ``cell_moduli``.

    Array attributes (membrane-local vertex ids m = c n + i; add ``vertex_offset`` for particles):
        edge_vertices [n_edge, 2] int32; edge_wings [n_edge, 2] int32; edge_length0 [n_edge] µm;
        tri_vertices [n_tri, 3] int32; tri_area0 [n_tri] µm²;
        cell_vertex_offsets, cell_tri_offsets [cell_count + 1]; cell_area0, cell_volume0 [cell_count];
        cell_moduli [cell_count, MODULI_COUNT] (``kernels/membrane_moduli.py``);
        vertex_cell [n_vertex]; vertex_edge_offsets/vertex_edges, vertex_tri_offsets/vertex_tris (CSR).
    Per-cell pass (``kernels/membrane_cells.py``): cell_area, cell_volume [cell_count] of the last
    ``compute_area_volume`` (or of a ``MembraneBounce.measure`` given them). Scratch: energies.
    """

    def __init__(self, mesh: RBCMesh, params, cell_count: int = 1,
                 vertex_offset: int = 0, device: str = "cpu", dtype=wp.float32,
                 area0: float | None = None, volume0: float | None = None):
        from .kernels.neighbours import make_box

        if cell_count < 1:
            raise InputError("membrane.cell_count", cell_count, "an integer >= 1")
        cell_params = tuple(params) if isinstance(params, (list, tuple)) else (params,) * cell_count
        if len(cell_params) != cell_count:
            raise InputError("membrane.params", f"{len(cell_params)} parameter sets",
                             f"one, or one per cell ({cell_count})")
        self.cell_params, self.params = cell_params, cell_params[0]
        self.cell_count, self.vertex_offset = cell_count, vertex_offset
        self.device, self.scalar = device, dtype
        self.vec = wp.vec3d if dtype == wp.float64 else wp.vec3f
        n = mesh.vertex_count
        top = build_topology(mesh.triangles, n)
        self.vertices_per_cell, self.vertex_count = n, n * cell_count
        self.edge_count, self.tri_count = len(top.edges) * cell_count, len(top.triangles) * cell_count

        def tile(a, step):  # replicate per cell, adding each cell's index shift
            return (a[None] + (np.arange(cell_count) * step).reshape(-1, *([1] * a.ndim))).reshape(-1, *a.shape[1:])

        sf = mesh.stress_free
        length0 = np.linalg.norm(sf[top.edges[:, 0]] - sf[top.edges[:, 1]], axis=1)
        tri = top.triangles
        area0_t = 0.5 * np.linalg.norm(np.cross(sf[tri[:, 1]] - sf[tri[:, 0]], sf[tri[:, 2]] - sf[tri[:, 0]]), axis=1)
        rest = mesh.vertices
        a, b, c = rest[tri[:, 0]], rest[tri[:, 1]], rest[tri[:, 2]]
        area0 = float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()) if area0 is None else area0
        volume0 = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0) if volume0 is None else volume0
        arr = lambda a, dt=wp.int32: wp.array(np.ascontiguousarray(a), dtype=dt, device=device)  # noqa: E731
        self.mean_length0 = float(length0.mean())
        self.edge_vertices = arr(tile(top.edges, n))
        self.edge_wings = arr(tile(top.edge_wings, n))
        self.edge_length0 = arr(np.tile(length0, cell_count), dtype)
        self.tri_vertices = arr(tile(tri, n))
        self.tri_area0 = arr(np.tile(area0_t, cell_count), dtype)
        self.cell_vertex_offsets = arr(np.arange(cell_count + 1) * n)
        self.cell_tri_offsets = arr(np.arange(cell_count + 1) * len(tri))
        self.cell_area0 = arr(np.full(cell_count, area0), dtype)
        self.cell_volume0 = arr(np.full(cell_count, volume0), dtype)
        self.cell_moduli = arr(np.array([moduli_row(p) for p in cell_params], np.float64), dtype)
        self.vertex_cell = arr(np.repeat(np.arange(cell_count), n))
        self.vertex_edge_offsets = arr(np.concatenate(
            [[0], (top.vertex_edge_offsets[1:][None] + (np.arange(cell_count) * len(top.vertex_edges))[:, None]).ravel()]))
        self.vertex_edges = arr(tile(top.vertex_edges, len(top.edges)))
        self.vertex_tri_offsets = arr(np.concatenate(
            [[0], (top.vertex_tri_offsets[1:][None] + (np.arange(cell_count) * len(top.vertex_tris))[:, None]).ravel()]))
        self.vertex_tris = arr(tile(top.vertex_tris, len(tri)))
        zeros = lambda k, dt=dtype: wp.zeros(k, dtype=dt, device=device)  # noqa: E731
        self.edge_energy, self.vertex_energy, self.tri_energy = (
            zeros(self.edge_count), zeros(self.vertex_count), zeros(self.tri_count))
        self.cell_area, self.cell_volume = zeros(cell_count), zeros(cell_count)
        # each vertex's bending factors (dE/dM, dE/dA), the bending force's first pass
        self.vertex_curvature = zeros((self.vertex_count, 2))
        self.cell_energy_area, self.cell_energy_volume = zeros(cell_count), zeros(cell_count)
        # the per-cell pass's other outputs (used by the bounce, not here) and its box: open
        self._open_box = make_box((1.0, 1.0, 1.0), (False, False, False))
        self._centre, self._extent = zeros(cell_count, wp.vec3), zeros(cell_count, wp.vec3)
        self._shift = zeros(cell_count, wp.vec3i)
        self._cell_replica = wp.zeros(cell_count, dtype=wp.int32, device=device)
        # per cell (seed, bond key offset) of the membrane-viscosity noise: one seed for all cells and
        # bond keys = global bond indices, unless a batch sets each cell's (set_noise_keys)
        self.cell_noise = wp.zeros((cell_count, 2), dtype=wp.int32, device=device)
        self._noise_seed = 0
        self._noise_keys_fixed = False
        self._no_step = wp.zeros(1, dtype=wp.int32, device=device)

    # -- helpers ---------------------------------------------------------------------------------
    def _s(self, value: float):
        return self.scalar(value)

    def positions_from(self, vertices: np.ndarray) -> wp.array:
        """Particle array [cell_count n] holding ``vertices`` [n, 3] (or [cell_count n, 3]) per cell."""
        x = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        if len(x) == self.vertices_per_cell:
            x = np.tile(x, (self.cell_count, 1))
        return wp.array(x, dtype=self.vec, device=self.device)

    def set_noise_seed(self, seed: int):
        """One membrane-noise seed for every cell (a host write when it changes: call it before a
        CUDA graph capture; nothing after ``set_noise_keys``)."""
        if not self._noise_keys_fixed and int(seed) != self._noise_seed:
            self.cell_noise.assign(np.tile(np.array([[int(seed), 0]], np.int32), (self.cell_count, 1)))
            self._noise_seed = int(seed)

    def set_noise_keys(self, seeds, bond_key_offsets):
        """Each cell's membrane-viscosity noise seed and bond key offset (int [cell_count] each): a
        batch gives replica r's cell the seed and bond keys of its run alone. Fixed from then on
        (``eval_forces``' seed is ignored)."""
        self.cell_noise.assign(np.stack([np.asarray(seeds, np.int64).astype(np.int32),
                                         np.asarray(bond_key_offsets, np.int32)], axis=1))
        self._noise_keys_fixed = True

    def set_cell_parameters(self, cell: int, params: "SimMembraneParameters"):
        """Give cell ``cell`` its own moduli (the table row the kernels read)."""
        rows = self.cell_moduli.numpy()
        rows[cell] = moduli_row(params)
        self.cell_moduli.assign(rows)
        self.cell_params = self.cell_params[:cell] + (params,) + self.cell_params[cell + 1:]
        self.params = self.cell_params[0]

    # -- the per-cell pass and the force terms (each adds into particle_f[vertex_offset + m]) -----
    def compute_area_volume(self, particle_x: wp.array, x_offset: int | None = None):
        """A and V of every cell into ``cell_area``, ``cell_volume`` (one tiled launch; vertex m at
        particle_x[x_offset + m], default ``vertex_offset``)."""
        from .kernels.membrane_cells import CELL_BLOCK, measure_cells
        off = self.vertex_offset if x_offset is None else int(x_offset)
        wp.launch_tiled(measure_cells, dim=[self.cell_count],
                        inputs=[particle_x, particle_x, off, self.cell_vertex_offsets, self.tri_vertices,
                                self.cell_tri_offsets, self._cell_replica, self._open_box],
                        outputs=[self.cell_area, self.cell_volume, self._centre, self._extent, self._shift],
                        block_dim=CELL_BLOCK, device=self.device)

    def _topology(self) -> list:
        return [self.edge_vertices, self.edge_wings, self.edge_length0, self.tri_vertices, self.tri_area0,
                self.vertex_edge_offsets, self.vertex_edges, self.vertex_tri_offsets, self.vertex_tris,
                self.vertex_cell, self.cell_moduli, self.cell_area, self.cell_volume, self.cell_area0,
                self.cell_volume0, self.vertex_curvature]

    def compute_curvature(self, particle_x: wp.array, x_offset: int | None = None):
        """Every vertex's bending factors (dE/dM, dE/dA) into ``vertex_curvature``, the first pass of the
        bending force, and its bending energy into ``vertex_energy`` (``kernels/membrane_bending.py``);
        vertex m at particle_x[x_offset + m]."""
        from .kernels.membrane_bending import eval_vertex_curvature
        off = self.vertex_offset if x_offset is None else int(x_offset)
        wp.launch(eval_vertex_curvature, self.vertex_count, device=self.device,
                  inputs=[particle_x, off, self.edge_vertices, self.edge_wings, self.tri_vertices,
                          self.vertex_edge_offsets, self.vertex_edges, self.vertex_tri_offsets, self.vertex_tris,
                          self.vertex_cell, self.cell_moduli],
                  outputs=[self.vertex_curvature, self.vertex_energy])

    def eval_forces(self, particle_x: wp.array, particle_f: wp.array, terms=("wlc", "bending", "area_volume"),
                    measured: bool = False, scale: float = 1.0, viscous=None):
        """Add ``scale`` × the conservative terms named in ``terms`` (subset of MEMBRANE_TERMS minus
        viscosity) in one launch, plus the membrane viscosity if ``viscous`` = (particle_v, dt, seed,
        step, thermal) is given (see ``eval_viscous_forces``). measured: ``cell_area``/``cell_volume``
        are already those of particle_x (this step's per-cell pass ran), else it runs here."""
        from .kernels.membrane_forces import (TERM_AREA_VOLUME, TERM_BENDING, TERM_VISCOSITY, TERM_WLC,
                                              eval_membrane_forces)
        bits = {"wlc": TERM_WLC, "bending": TERM_BENDING, "area_volume": TERM_AREA_VOLUME}
        mask = 0
        for term in terms:
            if term not in bits:
                raise InputError("membrane.terms", term, "wlc, bending, area_volume")
            mask |= int(bits[term])
        if mask & int(TERM_AREA_VOLUME) and not measured:
            self.compute_area_volume(particle_x)
        if mask & int(TERM_BENDING):
            self.compute_curvature(particle_x)
        particle_v, noise, seed, step = particle_x, 0.0, 0, self._no_step
        if viscous is not None:
            particle_v, dt, seed, step, thermal = viscous
            mask |= int(TERM_VISCOSITY)
            noise = math.sqrt(2.0 * self.params.kT / dt) if thermal else 0.0
            if not isinstance(step, wp.array):
                step = wp.array([int(step)], dtype=wp.int32, device=self.device)
            self.set_noise_seed(seed)
        wp.launch(eval_membrane_forces, self.vertex_count, device=self.device,
                  inputs=[particle_x, particle_v, self.vertex_offset, mask, *self._topology(), self._s(scale),
                          self._s(noise), self.cell_noise, step],
                  outputs=[particle_f])

    def eval_viscous_forces(self, particle_x: wp.array, particle_v: wp.array, particle_f: wp.array,
                            dt: float, seed: int, step, thermal: bool = True):
        """Dissipative bond forces, plus the random ones (k_BT, dt) when ``thermal``; ``step``: the
        step number (int) or a device int32 [1] counter (``State.step_counter``, for graph capture)."""
        self.eval_forces(particle_x, particle_f, terms=(), viscous=(particle_v, dt, seed, step, thermal))

    # -- energies (host totals, for tests and diagnostics) -----------------------------------------
    def energies(self, particle_x: wp.array) -> dict[str, float]:
        """Total energy of each term over all cells [k_BT]: wlc, bending, area, local_area, volume."""
        from .kernels.membrane_area_volume import eval_cell_constraint_energies, eval_local_area_energy
        from .kernels.membrane_wlc import eval_wlc_energy
        off, dev = self.vertex_offset, self.device
        wp.launch(eval_wlc_energy, self.edge_count, device=dev,
                  inputs=[particle_x, off, self.edge_vertices, self.edge_length0, self.vertex_cell, self.cell_moduli],
                  outputs=[self.edge_energy])
        self.compute_curvature(particle_x)
        wp.launch(eval_local_area_energy, self.tri_count, device=dev,
                  inputs=[particle_x, off, self.tri_vertices, self.tri_area0, self.vertex_cell, self.cell_moduli],
                  outputs=[self.tri_energy])
        self.compute_area_volume(particle_x)
        wp.launch(eval_cell_constraint_energies, self.cell_count, device=dev,
                  inputs=[self.cell_area, self.cell_volume, self.cell_area0, self.cell_volume0, self.cell_moduli],
                  outputs=[self.cell_energy_area, self.cell_energy_volume])
        return {"wlc": float(self.edge_energy.numpy().sum()), "bending": float(self.vertex_energy.numpy().sum()),
                "area": float(self.cell_energy_area.numpy().sum()),
                "local_area": float(self.tri_energy.numpy().sum()),
                "volume": float(self.cell_energy_volume.numpy().sum())}

    def cell_area_volume(self, particle_x: wp.array) -> tuple[np.ndarray, np.ndarray]:
        """Area [µm²] and volume [µm³] of each cell, shape [cell_count] each."""
        self.compute_area_volume(particle_x)
        return self.cell_area.numpy().astype(np.float64), self.cell_volume.numpy().astype(np.float64)


@dataclasses.dataclass(frozen=True)
class MembraneTimeStep:
    """The membrane's stiffest modes and its stable velocity-Verlet step.

    Attributes:
        stiffness: largest eigenvalue of the energy Hessian [k_BT/µm²] of each term (``wlc``,
            ``bending``, ``area_volume``) and of their sum (``total``).
        mass: vertex mass [sim mass units].
        stable_dt: 2 / ω_max with ω_max = sqrt(stiffness["total"]/mass) [sim time]: velocity Verlet
            is unstable beyond it.
    """

    stiffness: dict
    mass: float
    stable_dt: float

    def substeps(self, dt: float, safety: float = MEMBRANE_DT_SAFETY) -> int:
        """Inner steps n so that dt/n <= safety × stable_dt (n >= 1)."""
        return max(1, math.ceil(dt / (safety * self.stable_dt) - 1e-9))


def membrane_time_step(model: "MembraneModel", vertices: np.ndarray, mass: float, iterations: int = 40,
                       seed: int = 0) -> MembraneTimeStep:
    """Stiffest modes of the membrane at the shape ``vertices`` [n, 3] µm (one cell of ``model``,
    best float64): the largest eigenvalue of the Hessian H of each term by Lanczos iteration (full
    reorthogonalisation, ``iterations`` steps; its Ritz value approaches λ_max from below), H u from
    central differences of the forces, -(F(x + εu) - F(x - εu))/2ε. For vertices of mass ``mass`` the
    fastest mode has ω² = λ_max/m, and velocity Verlet needs h < 2/ω."""
    x0 = np.asarray(vertices, np.float64)
    xa = model.positions_from(x0)
    fa = wp.zeros_like(xa)
    eps = 1e-6 * float(np.abs(x0).max() + 1.0)

    def hessian_times(u, terms):
        out = []
        for sign in (1.0, -1.0):
            xa.assign(x0 + sign * eps * u.reshape(x0.shape))
            fa.zero_()
            model.eval_forces(xa, fa, terms)
            out.append(fa.numpy().astype(np.float64).ravel())
        return -(out[0] - out[1]) / (2.0 * eps)

    def largest_eigenvalue(terms):
        q = np.random.default_rng(seed).standard_normal(x0.size)
        basis, alpha, beta = [q / np.linalg.norm(q)], [], []
        for _ in range(iterations):
            w = hessian_times(basis[-1], terms)
            alpha.append(float(basis[-1] @ w))
            for b in basis:  # full reorthogonalisation (twice is enough)
                w -= (b @ w) * b
            for b in basis:
                w -= (b @ w) * b
            norm = float(np.linalg.norm(w))
            if norm < 1e-12 * abs(alpha[-1]):
                break
            beta.append(norm)
            basis.append(w / norm)
        k = len(alpha)
        t = np.diag(alpha) + np.diag(beta[:k - 1], 1) + np.diag(beta[:k - 1], -1)
        return float(np.linalg.eigvalsh(t)[-1])

    groups = {"wlc": ("wlc",), "bending": ("bending",), "area_volume": ("area_volume",),
              "total": ("wlc", "bending", "area_volume")}
    stiffness = {name: largest_eigenvalue(terms) for name, terms in groups.items()}
    return MembraneTimeStep(stiffness, float(mass), 2.0 / math.sqrt(stiffness["total"] / mass))


@dataclasses.dataclass
class Relaxation:
    """Result of one FIRE minimisation: positions [n, 3] µm, steps taken, final max force [k_BT/µm]."""

    x: np.ndarray
    steps: int
    max_force: float


def relax_fire(model: MembraneModel, x: np.ndarray, external: np.ndarray | None, max_steps: int,
               force_tolerance: float, dt_max: float = 1e-3) -> Relaxation:
    """Minimise membrane energy minus external work with FIRE (unit masses, standard parameters)."""
    xa = model.positions_from(x)
    fa = wp.zeros_like(xa)

    def forces(pos):
        xa.assign(pos)
        fa.zero_()
        model.eval_forces(xa, fa)
        f = fa.numpy()
        return f + external if external is not None else f

    x = x.copy()
    v = np.zeros_like(x)
    dt, alpha, n_positive = 0.1 * dt_max, 0.1, 0
    f = forces(x)
    for step in range(max_steps):
        max_force = float(np.abs(f).max())
        if max_force < force_tolerance:
            return Relaxation(x, step, max_force)
        if np.sum(f * v) > 0.0:
            v = (1.0 - alpha) * v + alpha * f * (np.linalg.norm(v) / np.linalg.norm(f))
            n_positive += 1
            if n_positive > 5:
                dt, alpha = min(1.1 * dt, dt_max), 0.99 * alpha
        else:
            v[:] = 0.0
            dt, alpha, n_positive = 0.5 * dt, 0.1, 0
        v += dt * f
        x += dt * v
        f = forces(x)
    return Relaxation(x, max_steps, float(np.abs(f).max()))
