"""RBC membrane validation without fluid (Fedosov 2010 model, Table I parameters).

``rbc-shape``: relax the 1000-vertex cell (stress-free oblate network, bending with c0 = 3, area and
volume constraints at A0 = 132.9 µm², V0 = 90.21 µm³) from the Evans-Fung-type start and compare the
semi-axes from the inertia tensor of the enclosed volume with the paper's a0 = 4.277, b0 = 4.272,
c0 = 1.442 µm (2 %), the area (0.5 %) and the volume (1 %).

``rbc-stretch``: optical-tweezers stretching (Mills et al. 2004; Suresh et al. 2005; protocol of
Fedosov 2010 / Korali): a total force +F and -F along x, each spread evenly over the 5 % of the
vertices with the largest and the smallest x; the cell relaxes at each force (continuation from the
previous force) and its axial (x) and transverse (y) diameters are compared with the Mills D1 data,
tolerance = half the experimental error bar.

Relaxation: FIRE (Bitzek et al., PRL 97, 170201 (2006)), a damped-dynamics minimiser, in float64;
converged when the largest vertex force is below ``force_tolerance`` [k_BT/µm].
"""
from __future__ import annotations

import csv
import os

import numpy as np
import warp as wp

from ..analysis.cell_shape import measure_cell_shape
from ..errors import InputError
from ..membrane import (TABLE_I_AREA_UM2, TABLE_I_TEMPERATURE_K, TABLE_I_VOLUME_UM3, MembraneModel,
                        MembraneParameters, relax_fire)
from ..rbc_mesh import load_rbc_mesh, mean_bond_length0
from ..units import K_B, UnitSystem
from . import Row, check, register

PAPER_SEMI_AXES_UM = (4.277, 4.272, 1.442)  # Chien et al., section III.B
FORCED_FRACTION = 0.05  # of the vertices at each end (Korali RBCStretch protocol)
PN_TO_SIM = 1e-12 / (K_B * TABLE_I_TEMPERATURE_K / 1e-6)  # 1 pN in k_BT/µm at 300 K
MILLS_CSV = os.path.join(os.path.dirname(__file__), "..", "data", "mills2004_d1.csv")


def build_model(device: str, params: MembraneParameters | None = None) -> tuple[MembraneModel, np.ndarray]:
    """Single-cell float64 model with Table I targets; returns (model, rest vertices [n, 3])."""
    mesh = load_rbc_mesh()
    params = params or MembraneParameters()
    units = UnitSystem(1e-6, K_B * TABLE_I_TEMPERATURE_K, 1.0)  # no dynamics here: time unit unused
    model = MembraneModel(mesh, params.to_sim(units, mean_bond_length0(mesh)), device=device, dtype=wp.float64,
                          area0=TABLE_I_AREA_UM2, volume0=TABLE_I_VOLUME_UM3)
    return model, mesh.vertices.copy()


def _positive(key: str, value, kind):
    """Option from the command line (a string) or Python, as ``kind`` > 0; None stays None."""
    if value is None:
        return None
    try:
        converted = kind(value)
    except (TypeError, ValueError):
        raise InputError(key, value, f"a number > 0 ({kind.__name__})") from None
    if not converted > 0:
        raise InputError(key, value, f"a number > 0 ({kind.__name__})")
    return converted


@register("rbc-shape")
def case_rbc_shape(device: str, quick: bool, max_steps: int | None = None,
                   force_tolerance: float | None = None) -> list[Row]:
    """Relaxed rest shape vs the paper's semi-axes, area and volume.

    quick: at most 4000 FIRE steps to a max force of 1e-2 k_BT/µm; full: 100000 steps to 1e-5.
    """
    max_steps = _positive("rbc-shape.max_steps", max_steps, int) or (4000 if quick else 100_000)
    force_tolerance = _positive("rbc-shape.force_tolerance", force_tolerance, float) or (1e-2 if quick else 1e-5)
    model, x = build_model(device)
    relaxed = relax_fire(model, x, None, max_steps, force_tolerance)
    shape = measure_cell_shape(relaxed.x, model_triangles(model))
    area, volume = model.cell_area_volume(model.positions_from(relaxed.x))
    info = {"steps": relaxed.steps, "max_force_kT_per_um": relaxed.max_force, "quick": quick}
    rows = [check("rbc-shape", name, value, expected, "um", 0.02, relative=True, **info)
            for name, value, expected in zip("abc", shape.semi_axes, PAPER_SEMI_AXES_UM)]
    rows.append(check("rbc-shape", "area", area[0], TABLE_I_AREA_UM2, "um^2", 0.005, relative=True, **info))
    rows.append(check("rbc-shape", "volume", volume[0], TABLE_I_VOLUME_UM3, "um^3", 0.01, relative=True, **info))
    return rows


def model_triangles(model: MembraneModel) -> np.ndarray:
    """Triangles of the model's first cell, local vertex ids [n_tri, 3]."""
    return model.tri_vertices.numpy()[: model.tri_count // model.cell_count]


def load_mills_d1() -> np.ndarray:
    """Mills et al. (2004) D1 digitisation rows (force_pN, axial, transverse, axial_err, transverse_err)."""
    with open(MILLS_CSV) as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return np.array([[float(r[k]) for k in ("force_pN", "axial_um", "transverse_um", "axial_err_um",
                                             "transverse_err_um")] for r in rows])


def stretch_cell(device: str, forces_pN, max_steps: int, force_tolerance: float):
    """Relax at rest, then at each force in ``forces_pN`` (ascending); returns [(F, D_axial, D_transverse, relax)]."""
    model, x = build_model(device)
    rest = relax_fire(model, x, None, max_steps, force_tolerance)
    x = rest.x - rest.x.mean(axis=0)
    n_forced = int(round(FORCED_FRACTION * len(x)))
    order = np.argsort(x[:, 0])
    left, right = order[:n_forced], order[-n_forced:]
    results = []
    for force in forces_pN:
        external = np.zeros_like(x)
        per_vertex = force * PN_TO_SIM / n_forced
        external[right, 0] = per_vertex
        external[left, 0] = -per_vertex
        relaxed = relax_fire(model, x, external, max_steps, force_tolerance)
        x = relaxed.x
        results.append((force, np.ptp(x[:, 0]), np.ptp(x[:, 1]), relaxed))
    return results


@register("rbc-stretch")
def case_rbc_stretch(device: str, quick: bool, forces: str | None = None, max_steps: int | None = None,
                     force_tolerance: float | None = None) -> list[Row]:
    """Axial and transverse diameters vs force against Mills et al. (2004), D1 digitisation.

    quick: Mills forces 0, 46.71, 108.91 and 192.92 pN, at most 4000 steps per force, tolerance
    1e-2 k_BT/µm; full: all 13 Mills forces, 100000 steps, 1e-4. ``forces``: comma-separated
    subset of the Mills forces [pN].
    """
    mills = load_mills_d1()
    if forces is not None:
        try:
            wanted = [float(f) for f in str(forces).split(",")]
        except ValueError:
            raise InputError("rbc-stretch.forces", forces, "comma-separated Mills forces in pN") from None
        picked = [int(np.argmin(np.abs(mills[:, 0] - f))) for f in wanted]
        if any(abs(mills[i, 0] - f) > 0.01 for i, f in zip(picked, wanted)):
            raise InputError("rbc-stretch.forces", forces, f"values from {mills[:, 0].tolist()}")
    else:
        picked = [0, 5, 8, 12] if quick else list(range(len(mills)))
    max_steps = _positive("rbc-stretch.max_steps", max_steps, int) or (4000 if quick else 100_000)
    force_tolerance = _positive("rbc-stretch.force_tolerance", force_tolerance, float) or (1e-2 if quick else 1e-4)
    rows = []
    for (force, axial, transverse, relaxed), i in zip(stretch_cell(device, mills[picked, 0], max_steps,
                                                                   force_tolerance), picked):
        info = {"force_pN": float(force), "steps": relaxed.steps, "max_force_kT_per_um": relaxed.max_force,
                "quick": quick}
        rows.append(check("rbc-stretch", "axial_diameter", axial, mills[i, 1], "um", mills[i, 3], **info))
        rows.append(check("rbc-stretch", "transverse_diameter", transverse, mills[i, 2], "um", mills[i, 4], **info))
    return rows
