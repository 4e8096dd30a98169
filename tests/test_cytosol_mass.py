"""The cytosol's viscosity contrast with "matched" mass (``scene.CYTOSOL_MASS_MODES``): its pairs' friction
factor s and its particles' mass s m give the solvent's friction spectrum and time step; the membrane
vertices' mass (1 + C)/2 m keeps their coupling friction rate; the reports weigh every particle."""

import numpy as np
import pytest

from warpdld.builder import build
from warpdld.cells import weigh_cytosol
from warpdld.errors import InputError
from warpdld.fluid import INNER_FRICTION_SLOPE, choose_parameters, friction_spectrum_max
from warpdld.kernels.particle_types import FLUID_INNER, MEMBRANE
from warpdld.model import lattice_lengths, make_fluid_box
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

BOX_UM = 12.0


def test_modes_set_mass_time_step_and_friction_excess():
    params = choose_parameters()[0]
    s = 1.0 + 4.0 / INNER_FRICTION_SLOPE
    matched = params.with_viscosity_ratio(5.0)
    assert matched.cytosol_mass == "matched" and matched.inner_friction_scale == pytest.approx(s)
    assert matched.dt == params.dt and matched.inner_mass_scale == pytest.approx(s)
    assert matched.vertex_mass_scale == pytest.approx(3.0) and matched.cytosol_friction_excess == 0.0
    solvent = params.with_viscosity_ratio(5.0, "solvent")
    assert solvent.dt == pytest.approx(params.dt / s)
    assert solvent.inner_mass_scale == 1.0 and solvent.vertex_mass_scale == 1.0
    assert solvent.cytosol_friction_excess == pytest.approx((s - 1.0) * params.friction_rate)
    # C < 1: a lighter cytosol would outrun the sound limit, and its friction is below λ anyway
    thin = params.with_viscosity_ratio(0.5)
    assert thin.inner_mass_scale == 1.0 and thin.vertex_mass_scale == 1.0 and thin.dt == params.dt
    assert thin.cytosol_friction_excess == 0.0
    with pytest.raises(InputError, match="cells.cytosol_mass"):
        params.with_viscosity_ratio(5.0, "heavy")


def _cytosol_box_spectrum(ratio: float, mode: str) -> float:
    """μ_max(M⁻¹Γ) [1/τ] of one 512-particle lattice box (the same positions every call), all of it
    cytosol of contrast ``ratio`` (``ratio`` 1: plain solvent)."""
    params = choose_parameters()[0]
    if ratio != 1.0:
        params = params.with_viscosity_ratio(ratio, mode)
    model, state = make_fluid_box(lattice_lengths((8, 8, 8), params.number_density), params, device="cpu", seed=5)
    if ratio != 1.0:
        model.particle_type.fill_(int(FLUID_INNER))
        weigh_cytosol(model, state, np.ones(model.particle_count, bool), params.inner_mass_scale)
    sim = Simulation(model, state, params, device="cpu", seed=2, cell_reorder=False)
    return friction_spectrum_max(sim, iterations=40)


def test_matched_cytosol_has_the_solvents_friction_spectrum():
    """Γ of cytosol pairs is s Γ; with M = s m the spectrum of M⁻¹Γ, which bounds the explicit step, is
    the solvent's exactly; with the solvent's mass it is s times larger."""
    plain = _cytosol_box_spectrum(1.0, "matched")
    s = choose_parameters()[0].with_viscosity_ratio(5.0).inner_friction_scale
    assert plain > 0.0
    assert _cytosol_box_spectrum(5.0, "matched") == pytest.approx(plain, rel=1e-4)
    assert _cytosol_box_spectrum(5.0, "solvent") == pytest.approx(s * plain, rel=1e-4)


def test_weigh_cytosol_keeps_its_mean_velocity_and_temperature():
    params = choose_parameters()[0]
    model, state = make_fluid_box(lattice_lengths((4, 4, 4), params.number_density), params, device="cpu", seed=3)
    n = model.particle_count
    inner = np.arange(n) % 3 == 0
    v0, w0, m0 = (a.numpy().astype(np.float64) for a in (state.particle_v, state.particle_omega, model.particle_mass))
    weigh_cytosol(model, state, inner, 4.0)
    v, m = state.particle_v.numpy().astype(np.float64), model.particle_mass.numpy()
    np.testing.assert_allclose(m[inner], 4.0 * m0[inner])
    np.testing.assert_array_equal(m[~inner], m0[~inner])
    np.testing.assert_allclose(model.particle_inertia.numpy()[inner], 4.0 * params.inertia, rtol=1e-6)
    np.testing.assert_allclose(v[inner].mean(0), v0[inner].mean(0), atol=1e-5)
    kinetic = lambda mass, u: (mass[:, None] * (u - u.mean(0)) ** 2).sum()  # noqa: E731
    assert kinetic(m[inner], v[inner]) == pytest.approx(kinetic(m0[inner], v0[inner]), rel=1e-5)
    np.testing.assert_array_equal(v[~inner], v0[~inner])
    np.testing.assert_allclose(state.particle_omega.numpy()[inner], w0[inner] / 2.0, rtol=1e-6)


@pytest.fixture(scope="module")
def cells_at_contrast():
    """The 12 µm box with one cell at C = 1, at C = 5 "matched" and at C = 5 "solvent" (CPU)."""
    built = {}
    for key, extra in (("c1", []), ("matched", ["cells.viscosity_ratio=5"]),
                       ("solvent", ["cells.viscosity_ratio=5", "cells.cytosol_mass=\"solvent\""])):
        scene = load_scene("scenes/periodic_box.toml", [f"geometry.box_um=[{BOX_UM},{BOX_UM},{BOX_UM}]",
                                                        "cells.count=1", *extra])
        built[key] = build(scene, "cpu")
    return built


def test_matched_contrast_keeps_the_time_step_and_weighs_cytosol_and_vertices(cells_at_contrast):
    _, _, _, c1 = cells_at_contrast["c1"]
    model, state, _, meta = cells_at_contrast["matched"]
    params = meta["params"]
    assert params.dt == c1["params"].dt  # the outer fluid's friction and the coupling bind, as at C = 1
    s = params.inner_friction_scale
    types, mass = model.particle_type.numpy(), model.particle_mass.numpy().astype(np.float64)
    inner = types == FLUID_INNER
    assert inner.sum() == meta["inner_fluid_count"] > 700
    np.testing.assert_allclose(mass[inner], s * params.mass, rtol=1e-6)
    np.testing.assert_allclose(mass[types == MEMBRANE], 3.0 * params.mass, rtol=1e-6)
    np.testing.assert_allclose(mass[types == 0], params.mass, rtol=1e-6)
    v = state.particle_v.numpy().astype(np.float64)
    t_cytosol = (mass[inner, None] * (v[inner] - v[inner].mean(0)) ** 2).sum() / (3.0 * inner.sum() * params.kT)
    assert t_cytosol == pytest.approx(1.0, abs=0.1)  # ~800 particles: ±3 % statistical
    _, _, _, slow = cells_at_contrast["solvent"]
    assert slow["params"].dt < params.dt / 4.0  # the cytosol's friction s λ binds


def test_reports_weigh_each_particle_and_state_the_cells_inertia(cells_at_contrast):
    from warpdld.driver import derived_numbers, velocity_stats

    rng = np.random.default_rng(1)
    mass = np.where(np.arange(3000) % 2 == 0, 1.0, 4.0)
    v = rng.normal(size=(3000, 3)) / np.sqrt(mass)[:, None]
    _, _, _, meta = cells_at_contrast["c1"]
    row = velocity_stats(v, mass, 10, meta["params"], meta["units"])
    v_cm = (mass[:, None] * v).sum(0) / mass.sum()  # no positions: one bin, about its mass-weighted mean
    expected = (mass[:, None] * (v - v_cm) ** 2).sum() / (3.0 * (3000 - 1))
    assert row["temperature_kT"] == pytest.approx(expected / meta["params"].kT, rel=1e-12)
    ratios = {}
    for key in ("c1", "matched"):
        model, _, _, meta = cells_at_contrast[key]
        d = derived_numbers(load_scene("scenes/periodic_box.toml", ["cells.count=1"]), meta)
        total = model.particle_mass.numpy()[model.particle_type.numpy() != 0].astype(np.float64).sum()
        volume = meta["cells"].volume0_um3
        assert d["cell_density_ratio"] == pytest.approx(total / (meta["params"].number_density * volume), rel=1e-5)
        ratios[key] = d["cell_density_ratio"]
    # C = 1: the vertices' mass on top of the cytosol's; matched C = 5: about 3 × and s × that
    assert 2.0 < ratios["c1"] < 2.4 and ratios["matched"] > 3.0 * ratios["c1"]


def test_resume_key_drops_the_cytosol_mass_only_without_a_contrast():
    from warpdld.driver import _resume_key

    old = {"cells": {"count": 1, "viscosity_ratio": 1.0}, "run": {}}
    new = {"cells": {"count": 1, "viscosity_ratio": 1.0, "cytosol_mass": "matched"}, "run": {}}
    assert _resume_key(old) == _resume_key(new)
    # a checkpoint of C = 5 written before the mode existed ran with the solvent's mass: not this scene
    old5 = {"cells": {"count": 1, "viscosity_ratio": 5.0}, "run": {}}
    new5 = {"cells": {"count": 1, "viscosity_ratio": 5.0, "cytosol_mass": "matched"}, "run": {}}
    assert _resume_key(old5) != _resume_key(new5)


@pytest.mark.parametrize("options, key", [({"cytosol_mass": "heavy"}, "--cytosol-mass"),
                                          ({"viscosity_ratio": 50.0}, "--viscosity-ratio")])
def test_cell_in_fluid_refuses_bad_contrast_options_before_any_work(options, key):
    from warpdld.validate.cells import cell_in_fluid

    with pytest.raises(InputError, match=key):
        cell_in_fluid("cpu", True, **options)
