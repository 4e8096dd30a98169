"""The one simulation object of a run (warpdld.builder.build_simulation): it owns its walls, cells and
flow samplers, its state_dict gathers each part's own state dict, a run restored from it continues
bit for bit (samplers included), and the first half kick sees every force term of the start state."""
import numpy as np
import pytest
import warp as wp

from warpdld.builder import build_run, build_simulation, make_simulation
from warpdld.flow_prerun import develop_flow
from warpdld.kernels.particle_types import FLUID_OUTER, MEMBRANE
from warpdld.scene import load_scene

wp.config.log_level = wp.LOG_WARNING

# the tiny DLD cell of scenes/sweep_tiny.toml, its flow averaged from the start
TINY = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=5.0", "geometry.row_shift_um=2.0",
        "fluid.number_density_per_um3=3.0", "fluid.cutoff_um=1.5", "cells.center_um=[0.0,8.0,5.0]",
        "flow.prerun_steps=60", "output.usd=false", 'output.fields=["stats","flow_field","cell"]',
        "output.flow_average_start_step=0"]


@pytest.fixture(scope="module")
def scene():
    return load_scene("scenes/dld_rbc.toml", TINY)


def test_state_dict_gathers_every_part_and_restores_bit_for_bit(scene):
    sim = build_simulation(scene, "cpu")
    assert set(sim.samplers) == {"sampler", "gap_sampler"} and sim.walls is not None and sim.cells is not None
    d = sim.state_dict()
    assert sorted(d) == sorted(sim.state_dict_keys())
    prefixes = {k.split("/")[0] for k in d}
    assert prefixes == {"state", "model", "cells", "walls", "sampler", "gap_sampler", "seeds", "neighbour_x_ref"}
    sim.run(20)
    saved = sim.state_dict()
    sim.run(20)
    resumed = build_simulation(scene, "cpu")
    resumed.load_state_dict(saved)
    resumed.run(20)
    a, b = sim.state_dict(), resumed.state_dict()
    assert a["sampler/samples"][0] > 0
    for k in a:
        assert np.array_equal(a[k], b[k]), k

    with pytest.raises(KeyError, match="walls/"):
        resumed.load_state_dict({k: v for k, v in saved.items() if not k.startswith("walls/")})
    with pytest.raises(ValueError, match="seeds"):
        resumed.load_state_dict({**saved, "seeds": np.array([saved["seeds"][0] + 1])})
    with pytest.raises(ValueError, match="taken"):
        resumed.add_sampler("walls", resumed.samplers["sampler"])


def test_first_half_kick_sees_wall_and_membrane_forces(scene, tmp_path):
    dev = develop_flow(scene, "cpu", str(tmp_path), log=lambda m: None)
    model, state, walls, meta = build_run(scene, "cpu", dev, dev.info())
    assert np.abs(walls.wall_shear_force.numpy()).max() > 0.0  # the developed flow's no-slip forces
    sim = make_simulation(scene, "cpu", model, state, walls, meta, developed=True)
    f_start = sim.state.particle_f.numpy().copy()
    sim._compute_forces()  # the pair forces alone, of the same state
    extra = np.linalg.norm(f_start - sim.state.particle_f.numpy(), axis=1)
    types = sim.model.particle_type.numpy()
    x = sim.state.particle_x.numpy()
    # the membrane's own forces (area and volume constraints of the placed cell)
    assert extra[types == MEMBRANE].max() > 0.0
    # the adaptive wall force acts on near-wall fluid and nowhere beyond the cutoff of a wall
    d, _, _ = meta["geometry"].signed_distance(x, device="cpu")
    fluid = types == FLUID_OUTER
    assert extra[fluid & (d < meta["params"].cutoff)].max() > 0.0
    assert extra[fluid & (d > meta["params"].cutoff + 1e-3) & (x[:, 2] > 2.0) & (x[:, 2] < 8.0)
                 & (np.linalg.norm(x - x[types == MEMBRANE].mean(axis=0), axis=1) > 6.0)].max() == 0.0
