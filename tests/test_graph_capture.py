"""Captured graphs with the rebuild inside them give bitwise the run of uncaptured steps: the flow-only
DLD cell (a sampler joining after the first capture) and the cell in the DLD flow (walls, membrane,
bounce, drive, samplers: the whole step). On CUDA these are CUDA graphs with conditional nodes; on the
CPU Warp records the same launches as a CPU graph (APIC), which skips every kernel while it records, so
a step whose host code used a device value inside a block (read it back to decide, say) would
differ from the uncaptured run here too. ``WARPDLD_TEST_DEVICE=cuda:0`` runs them on a GPU."""
import os

import numpy as np
import pytest
import warp as wp

from warpdld.builder import build, build_run, make_simulation
from warpdld.flow_prerun import develop_flow
from warpdld.scene import load_scene
from warpdld.simulation import Simulation

DEVICE = os.environ.get("WARPDLD_TEST_DEVICE", "cpu")
# the cell in the tiny DLD cell of scenes/sweep_tiny.toml, its flow sampled from the start
TINY_RBC = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=5.0", "geometry.row_shift_um=2.0",
            "fluid.number_density_per_um3=3.0", "fluid.cutoff_um=1.5", "cells.center_um=[0.0,8.0,5.0]",
            "flow.prerun_steps=60", "output.usd=false", 'output.fields=["stats","flow_field","cell"]',
            "output.flow_average_start_step=0"]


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


def test_the_cell_in_the_flow_captured_equals_uncaptured(tmp_path):
    scene = load_scene("scenes/dld_rbc.toml", TINY_RBC)
    dev = develop_flow(scene, DEVICE, str(tmp_path), log=lambda m: None)
    sims = []
    for graph_steps in (20, 0):
        model, state, walls, meta = build_run(scene, DEVICE, dev, dev.info())
        sim = make_simulation(scene, DEVICE, model, state, walls, meta, developed=True)
        sim.graph_steps = graph_steps
        sims.append(sim)
    captured, plain = sims
    b0 = captured.neighbours.builds
    for sim in sims:
        sim.run(200)
    assert captured._graph is not None and captured.neighbours.builds > b0
    a, b = captured.state_dict(), plain.state_dict()
    assert a["sampler/samples"][0] > 0 and a["cells/bounce_counters"].sum() > 0  # sampled, bounced
    assert [k for k in a if not np.array_equal(a[k], b[k])] == []
