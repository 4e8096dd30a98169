"""Batched replicas (warpdld.batch): two DLD cells that differ in Ca, row shift and seed (and C), advanced by
one set of launches, are each bitwise their run alone, through Verlet-list rebuilds that the two
replicas need at different steps, and a frozen (decided) replica changes nothing of the other; and
scenes that cannot share launches are refused by name."""
import dataclasses
import os

import numpy as np
import pytest
import warp as wp

from warpdld.batch import Batch, _check_batchable, build_replica, replica_summary, run_batch
from warpdld.errors import InputError
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

wp.config.log_level = wp.LOG_WARNING

# the tiny DLD cell of scenes/sweep_tiny.toml (λ = 16 µm, D = 5 µm, 3 particles/µm³, 1000-vertex cell)
TINY = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=5.0", "fluid.number_density_per_um3=3.0",
        "fluid.cutoff_um=1.5", "cells.center_um=[0.0,8.0,5.0]", "flow.prerun_steps=60", "output.usd=false"]
POINTS = [(0.05, 1.0, 3), (0.4, 2.0, 4)]  # (Ca, Δλ [µm], seed)
STEPS = 150
# the device of the comparison (cuda:0 on a GPU machine: the claim is bitwise there too)
DEVICE = os.environ.get("WARPDLD_TEST_DEVICE", "cpu")


def scene(ca, shift, seed, *extra):
    return load_scene("scenes/dld_rbc.toml", TINY + [f"flow.capillary_number={ca}", f"geometry.row_shift_um={shift}",
                                                      f"run.seed={seed}", *extra])


@pytest.fixture(scope="module")
def flows(tmp_path_factory):
    return str(tmp_path_factory.mktemp("flows"))


@pytest.fixture(scope="module")
def alone(flows):
    """Each point run alone for STEPS steps: (Simulation, list builds)."""
    out = []
    for point in POINTS:
        run = build_replica(scene(*point), DEVICE, flows, log=lambda m: None)
        sim = Simulation(run.model, run.state, run.meta["params"], device=DEVICE, seed=run.scene.run.seed,
                         cells=run.meta["cells"], walls=run.walls)
        sim.run(STEPS)
        out.append(sim)
    return out


def test_each_replica_is_bitwise_its_run_alone(alone, flows):
    batch = Batch([build_replica(scene(*p), DEVICE, flows, log=lambda m: None) for p in POINTS], DEVICE)
    assert batch.bitwise_alone == [True, True]
    # the batch runs as captured graphs (Warp's CPU graphs on the CPU), its replicas' own list rebuilds
    # and the freeze below inside and between them; each alone run is uncaptured on the CPU
    batch.sim.graph_steps = 10
    batch.sim.run(STEPS)
    assert batch.sim._graph is not None
    builds = [sim.neighbours.builds for sim in alone]
    # the replicas rebuilt their lists at different steps (the batch's count, their union, exceeds
    # each one's), so the per-replica rebuild is what keeps each one's sums in its alone order
    assert batch.sim.neighbours.builds > max(builds)
    for r, sim in enumerate(alone):
        idx = batch.replica_particles(r)
        assert np.array_equal(sim.model.particle_id.numpy(), batch.sim.model.particle_id.numpy()[idx])
        for name in ("particle_x", "particle_v", "particle_omega", "particle_density"):
            a, b = getattr(sim.state, name).numpy(), getattr(batch.sim.state, name).numpy()[idx]
            assert np.array_equal(a, b), (r, name, float(np.abs(a - b).max()))
        assert np.array_equal(sim.model.replica_body_force.numpy()[0], batch.sim.model.replica_body_force.numpy()[r])
        assert np.array_equal(sim.walls.wall_shear_force.numpy(),
                              batch.walls.wall_shear_force.numpy().reshape(2, -1, 3)[r])
    # run on to a per-replica summary (nothing is decided in 20 steps: the verdict is pending)
    result = run_batch(batch, 20, 10, log=lambda m: None)
    assert result.steps == 20 and [len(t) for t in result.tracks] == [3, 3]
    for r, (ca, shift, seed) in enumerate(POINTS):
        s = replica_summary(batch, result, r)
        assert (s["Ca"], s["row_shift_um"], s["seed"], s["bitwise_alone"]) == (ca, shift, seed, True)
        assert s["verdict_decided"] is False and s["rows_crossed"] == 0 and s["I_d"] is None
        assert s["u_rbc_um_s"] > 0.0 and s["u_rbc_over_U_ave"] > 0.0  # carried downstream by the flow
    # a frozen replica (decided, in a sweep) stands still, and so do its walls' adaptive forces and
    # drive through their updates; the other runs on as alone, bit for bit
    alone[1].run(20)  # to the batch's step
    batch.freeze(0)
    frozen = batch.replica_particles(0)
    w = batch.walls

    def wall_state(r):
        return (w.wall_shear_force.numpy().reshape(2, -1, 3)[r], w.wall_density_force.numpy().reshape(2, -1)[r],
                w.wall_pressure_term.numpy()[r], batch.sim.model.replica_body_force.numpy()[r])

    x0, walls0 = batch.sim.state.particle_x.numpy()[frozen], wall_state(0)
    n = max(w.settings.update_interval, w.settings.lateral_interval) + 1  # at least one of each update
    batch.sim.run(n)
    alone[1].run(n)
    assert np.array_equal(batch.sim.state.particle_x.numpy()[frozen], x0)
    assert [np.array_equal(a, b) for a, b in zip(wall_state(0), walls0)] == [True] * 4
    idx = batch.replica_particles(1)
    for name in ("particle_x", "particle_v"):
        assert np.array_equal(getattr(alone[1].state, name).numpy(), getattr(batch.sim.state, name).numpy()[idx])
    assert np.array_equal(alone[1].walls.wall_density_force.numpy(), w.wall_density_force.numpy().reshape(2, -1)[1])
    assert np.array_equal(alone[1].model.replica_body_force.numpy()[0], batch.sim.model.replica_body_force.numpy()[1])


def test_replicas_of_different_contrast_share_a_batch_and_are_bitwise_alone(flows):
    """C = 1 beside C = 5 with the "matched" cytosol mass (dt that of C = 1): the contrast is a
    per-replica row of the force pass and the C = 5 replica's heavier cytosol and vertices are gathered
    with it, so each replica steps as its run alone (the C = 1 one without the contrast branch)."""
    points = [(0.05, 1.0, 3, "cells.viscosity_ratio=1"), (0.4, 2.0, 4, "cells.viscosity_ratio=5")]
    runs = [build_replica(scene(*p), DEVICE, flows, log=lambda m: None) for p in points]
    alone = [Simulation(r.model, r.state, r.meta["params"], device=DEVICE, seed=r.scene.run.seed,
                        cells=r.meta["cells"], walls=r.walls) for r in runs]
    masses = [sim.model.particle_mass.numpy().copy() for sim in alone]
    assert masses[0].max() == masses[0].min() and masses[1].max() > 2.0 * masses[1].min()  # C = 5: s m, 3 m
    assert (alone[0].has_contrast, alone[1].has_contrast) == (False, True)
    batch = Batch([build_replica(scene(*p), DEVICE, flows, log=lambda m: None) for p in points], DEVICE)
    assert batch.sim.has_contrast
    np.testing.assert_allclose(batch.sim.replica_contrast.numpy()[:, 2], [1.0, 5.0])
    for sim in alone:
        sim.run(40)
    batch.sim.run(40)
    for r, sim in enumerate(alone):
        idx = batch.replica_particles(r)
        for mine, theirs, names in ((sim.model, batch.sim.model, ("particle_mass", "particle_inertia", "particle_type")),
                                    (sim.state, batch.sim.state, ("particle_x", "particle_v"))):
            for name in names:
                assert np.array_equal(getattr(mine, name).numpy(), getattr(theirs, name).numpy()[idx]), (r, name)


def test_scenes_that_cannot_share_launches_are_refused(flows):
    a = build_replica(scene(0.05, 1.0, 3), "cpu", flows, log=lambda m: None)
    cells = lambda run, **kw: dataclasses.replace(run, scene=dataclasses.replace(  # noqa: E731
        run.scene, cells=dataclasses.replace(run.scene.cells, **kw)))
    # the "solvent" cytosol mass: C sets dt, so C must agree (the default "matched" C may differ)
    with pytest.raises(InputError, match="cells.viscosity_ratio"):
        _check_batchable([cells(a, cytosol_mass="solvent"), cells(a, cytosol_mass="solvent", viscosity_ratio=5.0)])
    with pytest.raises(InputError, match="cells.cytosol_mass"):
        _check_batchable([a, cells(a, cytosol_mass="solvent")])
    other_post = dataclasses.replace(a, meta={**a.meta, "geometry": dataclasses.replace(
        a.meta["geometry"], post_diameter_um=6.0)})
    with pytest.raises(InputError, match="geometry"):
        _check_batchable([a, other_post])
