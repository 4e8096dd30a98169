"""Captured CUDA graphs with the rebuild inside them give bitwise the run of uncaptured steps (CUDA
only: the CPU has no graphs, and CI runs on the CPU, so this runs on the GPU machine)."""
import numpy as np
import pytest
import warp as wp

from warpdld.builder import build
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device")


def _sim(graph_steps):
    scene = load_scene("scenes/dld_flow.toml", ["geometry.spacing_um=10.5", "geometry.post_diameter_um=7.5",
                                                "geometry.height_um=4.0", "geometry.row_shift_um=0.72"])
    model, state, walls, meta = build(scene, "cuda:0")
    return Simulation(model, state, meta["params"], device="cuda:0", seed=3, graph_steps=graph_steps, walls=walls)


def test_captured_blocks_with_in_graph_rebuilds_equal_uncaptured_steps():
    captured, plain = _sim(25), _sim(0)
    b0 = captured.neighbours.builds
    captured.run(200)
    plain.run(200)
    for sim in (captured, plain):  # a sampler joining after the first capture is sampled in the next graphs
        sim.add_sampler("gap", sim.walls.gap_sampler(10, start_step=sim.step_count))
    captured.run(200)
    plain.run(200)
    assert captured.samplers["gap"].raw()[1] == plain.samplers["gap"].raw()[1] >= 19
    assert np.array_equal(captured.samplers["gap"].raw()[0], plain.samplers["gap"].raw()[0])
    assert captured.neighbours.builds > b0 + 2  # the list was rebuilt inside the graphs
    assert captured.neighbours.builds == plain.neighbours.builds
    for name in ("particle_x", "particle_v", "particle_omega"):
        assert np.array_equal(getattr(captured.state, name).numpy(), getattr(plain.state, name).numpy()), name
