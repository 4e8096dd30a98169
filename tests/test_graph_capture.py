"""Captured graphs with the rebuild inside them give bitwise the run of uncaptured steps: the flow-only
DLD cell, with a sampler joining after the first capture (the cell in the flow, captured, is
``tests/test_batch.py``'s batch against its replicas' runs alone). On CUDA these are CUDA graphs
with conditional nodes; on the CPU Warp records the same launches as a CPU graph (APIC), which
skips every kernel while it records, so a step whose host code used a device value inside a block
(read it back to decide, say) would differ from the uncaptured run here too.
``WARPDLD_TEST_DEVICE=cuda:0`` runs them on a GPU."""
import os

import numpy as np

from warpdld.builder import build
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

DEVICE = os.environ.get("WARPDLD_TEST_DEVICE", "cpu")


def _flow_sim(graph_steps):
    scene = load_scene("scenes/dld_flow.toml", ["geometry.spacing_um=10.5", "geometry.post_diameter_um=7.5",
                                                "geometry.height_um=4.0", "geometry.row_shift_um=0.72"])
    model, state, walls, meta = build(scene, DEVICE)
    return Simulation(model, state, meta["params"], device=DEVICE, seed=3, graph_steps=graph_steps, walls=walls)


def test_captured_blocks_with_in_graph_rebuilds_equal_uncaptured_steps():
    captured, plain = _flow_sim(25), _flow_sim(0)
    b0 = captured.neighbours.builds
    captured.run(200)
    plain.run(200)
    assert captured._graph is not None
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
