"""The flow-only pre-run (warpdld.flow_prerun): what its cache key depends on, the body-force rescale
that makes the realised u_max the designed one, the atomic cache, and loading it into a fresh build."""
import os

import numpy as np
import pytest
import warp as wp

import warpdld.builder as builder
from warpdld import flow_prerun as fp
from warpdld.scene import scene_from_dict

wp.config.log_level = wp.LOG_WARNING


def key_of(**sections):
    base = {"geometry": {"kind": "dld", "row_shift_um": 2.4}, "cells": {"count": 1},
            "flow": {"capillary_number": 0.1}, "run": {"steps": 1}}
    for name, values in sections.items():
        base[name] = {**base.get(name, {}), **values}
    scene = fp.flow_only_scene(scene_from_dict(base))
    params, units, report = builder.fluid_parameters(scene)
    return fp.cache_key(scene, builder.step_parameters(scene, params, units, report), report)[0]


def test_cache_key_follows_the_flow_not_the_cell_or_the_seed():
    k = key_of()
    # a sweep over Ca (the cell's moduli) or seeds at one Δλ shares the developed flow
    assert key_of(flow={"capillary_number": 0.01}) == k
    assert key_of(run={"seed": 9}) == k
    assert key_of(cells={"shear_modulus_uN_m": 9.0, "orientation_deg": [30.0, 0.0]}) == k
    # and over the contrast C: the flow-only run has no cytosol, and its "matched" mass keeps dt
    assert key_of(cells={"viscosity_ratio": 5.0}) == k
    # the geometry, the row shift, the fluid, the drive and the pre-run length shape it
    for changed in ({"geometry": {"row_shift_um": 3.6}}, {"geometry": {"height_um": 12.0}},
                    {"fluid": {"viscosity_Pas": 1.2e-3}}, {"flow": {"target_umax_um_s": 800.0}},
                    {"flow": {"zero_lateral_flux": False}}, {"flow": {"prerun_steps": 100}},
                    {"cells": {"viscosity_ratio": 5.0, "cytosol_mass": "solvent"}}):  # this contrast divides dt
        assert key_of(**changed) != k, changed


def test_cache_key_ignores_the_verlet_skin():
    """The skin is a speed choice (the list is exact within the cutoff): flows developed at 0.2 µm,
    the default before session 26, serve runs at today's 0.1 µm."""
    import dataclasses

    scene = fp.flow_only_scene(scene_from_dict({"geometry": {"kind": "dld", "row_shift_um": 2.4},
                                                "cells": {"count": 1}, "run": {"steps": 1}}))
    params, units, report = builder.fluid_parameters(scene)
    stepped = builder.step_parameters(scene, params, units, report)
    assert stepped.skin == pytest.approx(0.1)
    keys = {fp.cache_key(scene, dataclasses.replace(stepped, skin=s), report)[0] for s in (0.05, 0.1, 0.2)}
    assert len(keys) == 1
    assert fp.cache_key(scene, dataclasses.replace(stepped, cutoff=1.1), report)[0] not in keys


def test_needs_prerun_only_for_a_cell_in_a_body_force_channel():
    def scene(**s):
        return scene_from_dict({"run": {"steps": 1}, **s})
    assert fp.needs_prerun(scene(cells={"count": 1}))
    assert not fp.needs_prerun(scene())
    assert not fp.needs_prerun(scene(geometry={"kind": "box", "box_um": [12.0, 12.0, 12.0]}, cells={"count": 1}))
    assert not fp.needs_prerun(scene(geometry={"kind": "plates", "box_um": [12.0, 12.0, 10.0]}, cells={"count": 1},
                                     flow={"drive": "shear", "shear_rate_per_s": 100.0}))


PLATES = {"geometry": {"kind": "plates", "box_um": [6.0, 6.0, 5.0]},
          "fluid": {"number_density_per_um3": 3.0, "cutoff_um": 1.5},
          "flow": {"zero_lateral_flux": False, "prerun_steps": 60}, "run": {"steps": 1}}


def scripted_flow(monkeypatch, rounds):
    """Replace the pre-run's measurement by scripted rounds of (u_max of the window, of its first
    half, of its second half) [µm/s]: the rescale logic, not the quick box's transients, is tested."""
    script = iter([u for r in rounds for u in r])

    def measured(*args, **kwargs):
        u = next(script)
        return {"u_max_um_s": u, "U_ave_um_s": 0.6 * u, "Re": 2.5e-4 * u, "Ma": 5e-6 * u}
    monkeypatch.setattr(fp, "flow_analysis", measured)


def test_a_settled_miss_rescales_the_body_force_by_target_over_measured(tmp_path, monkeypatch):
    """Stokes flow is linear: a settled u_max 1.4× the target scales the body force by 1/1.4 and
    another round develops; a settled round within 5 % is the last. The result is stored atomically
    and loads back unchanged, and loads into a fresh build with the step counter at 0."""
    scripted_flow(monkeypatch, [(1400.0, 1400.0, 1410.0), (1020.0, 1015.0, 1025.0)])
    scene = scene_from_dict(PLATES)
    lines = []
    dev = fp.develop_flow(scene, "cpu", str(tmp_path), log=lines.append)
    r1, r2 = dev.rounds
    assert r1["settled"] and r2["settled"]
    assert r2["body_force_pN"] == pytest.approx(r1["body_force_pN"] * 1000.0 / 1400.0, rel=1e-6)
    assert r2["steps"] - r1["steps"] == 40  # develop and average one third each
    assert dev.measured["u_max_um_s"] == 1020.0 and not any("warning" in line for line in lines)
    units = builder.fluid_parameters(scene)[1]
    assert dev.body_force * units.force_N * 1e12 == pytest.approx(r2["body_force_pN"], rel=1e-6)
    assert sorted(os.listdir(tmp_path)) == [f"flow_{dev.key}.ckpt", f"flow_{dev.key}.lock"]  # no temporary file

    again = fp.develop_flow(scene, "cpu", str(tmp_path), log=lines.append)
    assert again.loaded and again.measured == dev.measured and again.body_force == dev.body_force
    assert all(np.array_equal(again.arrays[k], v) for k, v in dev.arrays.items())
    model, state, walls, meta = builder.build(fp.flow_only_scene(scene), "cpu", cells=False)
    fp.load_into(again, model, state, walls)
    assert state.step == 0 and dev.arrays["state/step_counter"][0] == r2["steps"]
    np.testing.assert_array_equal(state.particle_v.numpy(), again.arrays["state/particle_v"])
    assert model.replica_body_force.numpy()[0, 0] == pytest.approx(again.body_force, rel=1e-6)


def test_a_miss_far_beyond_the_drift_rescales_while_still_drifting(tmp_path, monkeypatch):
    """The paper's cell on an H100 (session 24): u_max 494 µm/s against 1000 with a 7 % drift between
    the halves. A 51 % miss is no transient of 7 %: the force is scaled by 1000/494 and the next,
    settled round is within 5 % (no warning)."""
    scripted_flow(monkeypatch, [(494.0, 511.0, 475.0), (1010.0, 1005.0, 1015.0)])
    lines = []
    dev = fp.develop_flow(scene_from_dict(PLATES), "cpu", str(tmp_path), log=lines.append)
    r1, r2 = dev.rounds
    assert not r1["settled"] and r2["settled"]
    assert r2["body_force_pN"] == pytest.approx(r1["body_force_pN"] * 1000.0 / 494.0, rel=1e-6)
    assert dev.measured["u_max_um_s"] == 1010.0 and not any("warning" in line for line in lines)


@pytest.mark.parametrize("case", ["developing", "explicit force"])
def test_no_rescale_while_developing_or_for_an_explicit_body_force(tmp_path, monkeypatch, case):
    if case == "developing":  # the halves differ by 10 %, the miss is 20 %: maybe a transient
        scripted_flow(monkeypatch, [(800.0, 760.0, 840.0)])
        scene = scene_from_dict(PLATES)
    else:
        scripted_flow(monkeypatch, [(1400.0, 1400.0, 1400.0)])
        scene = scene_from_dict({**PLATES, "flow": {**PLATES["flow"], "body_force_pN": 0.05}})
    lines = []
    dev = fp.develop_flow(scene, "cpu", str(tmp_path), log=lines.append)
    assert len(dev.rounds) == 1
    warned = [line for line in lines if "warning" in line]
    if case == "developing":
        assert not dev.rounds[0]["settled"] and len(warned) == 1 and "still developing" in warned[0]
    else:
        assert dev.rounds[0]["body_force_pN"] == pytest.approx(0.05, rel=1e-6) and not warned


def test_u_max_and_u_ave_are_the_papers_definitions():
    """u_max: "the maximal value in the parabolic velocity profile" in the gap (quartic fit through the
    mid-plane profile; plates: parabola through the plane-averaged u_x(z)); U_ave: the average fluid
    velocity, particle-weighted over the whole cell (empty bins, i.e. solids, do not count)."""
    from warpdld.analysis.flow import GapProfile, GridField, channel_umax, flow_summary, gap_umax

    rng = np.random.default_rng(0)
    s = (np.arange(50) + 0.5) * 0.2  # across a gap of 10 µm
    u = 3.0 * 4.0 * s * (10.0 - s) / 100.0 + rng.normal(0.0, 0.05, s.size)  # peak 3.0 plus noise
    profile = GapProfile(np.arange(51) * 0.2, u, u)
    assert gap_umax(profile) == pytest.approx(3.0, abs=0.03)
    assert np.max(u) > gap_umax(profile) + 0.03  # the noisy largest point would be biased high

    z = (np.arange(10) + 0.5) * 0.5
    ux = 2.0 * 4.0 * z * (5.0 - z) / 25.0  # plane Poiseuille, u_max = 2
    count = np.ones((4, 4, 10)) * 3.0
    velocity = np.zeros((4, 4, 10, 3))
    velocity[..., 0] = ux + rng.normal(0.0, 0.05, (4, 4, 10))
    count[0, 0, :] = 0.0  # a solid column: no particles, no weight
    velocity[0, 0, :, 0] = 50.0
    field = GridField(np.zeros(3), np.array([1.0, 1.0, 0.5]), count, velocity, 10)
    assert channel_umax(field) == pytest.approx(2.0, abs=0.03)
    out = flow_summary(field, 60.0, 4.0, mass=1.0, number_density=3.0, viscosity=2.0, sound_speed=100.0, gap_um=5.0)
    filled = count > 0
    assert out["U_ave"] == pytest.approx(velocity[..., 0][filled].mean(), rel=1e-12)
    assert out["Re"] == pytest.approx(3.0 * 5.0 * out["u_max"] / 2.0) and out["Ma"] == pytest.approx(out["u_max"] / 100.0)
