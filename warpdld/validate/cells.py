"""The cell in the fluid: ``cell-in-fluid``.

One RBC (the 1000-vertex membrane, Table I moduli) at rest in a 12 µm periodic box of SDPD fluid at
9 µm⁻³, in equilibrium: no flow, so every check has an exact expectation.

- ``membrane_temperature_kT``: the vertices' kinetic temperature, averaged over the run after a
  warm-up of 200 steps; the coupling's noise and friction, the bounce and the membrane forces must
  leave it at the fluid's k_BT (tolerance 3 %).
- ``fluid_temperature_kT``: the same for the fluid (1 %).
- ``relabelled_fluid``: fluid particles on the wrong side at the end, by a fresh winding-number
  labelling against the types carried since the build (expected 0: bounce-back lost none).
- ``momentum_drift``: |ΔP| of everything over √(N m k_BT) (the thermal momentum scale; 1e-4).
- ``area_deviation_max``, ``volume_deviation_max``: worst |A/A0 − 1|, |V/V0 − 1| sampled (1 %).

quick: 1 000 steps; full: 20 000 steps (a GPU).
"""
from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from ..builder import build
from ..errors import InputError
from ..scene import scene_from_dict
from ..simulation import Simulation
from . import Row, check, register

BOX_UM = 12.0
WARMUP_STEPS = 200
SAMPLE_EVERY = 20


@register("cell-in-fluid")
def cell_in_fluid(device: str, quick: bool, steps: int = 0, **opts) -> list[Row]:
    """Options: ``steps`` (0: 1 000 quick, 20 000 full)."""
    steps = int(steps) or (1000 if quick else 20000)
    if steps <= WARMUP_STEPS:
        raise InputError("--steps", steps, f"more than the {WARMUP_STEPS} warm-up steps")
    scene = scene_from_dict({"geometry": {"kind": "box", "box_um": [BOX_UM] * 3}, "cells": {"count": 1},
                             "run": {"steps": steps}, "source": "cell-in-fluid"})
    t0 = time.perf_counter()
    model, state, _, meta = build(scene, device)
    cells, params = meta["cells"], meta["params"]
    sim = Simulation(model, state, params, device=device, seed=scene.run.seed, cells=cells)
    off = cells.vertex_offset
    mass = model.particle_mass.numpy().astype(np.float64)
    p0 = (mass[:, None] * state.particle_v.numpy()).sum(axis=0)
    t_membrane, t_fluid, area_dev, volume_dev = [], [], 0.0, 0.0
    done = 0
    while done < steps:
        chunk = min(SAMPLE_EVERY, steps - done)
        sim.run(chunk)
        done += chunk
        if done <= WARMUP_STEPS:
            continue
        v = state.particle_v.numpy().astype(np.float64)
        t_membrane.append(params.mass * (v[off:] ** 2).sum(axis=1).mean() / (3.0 * params.kT))
        t_fluid.append(params.mass * (v[:off] ** 2).sum(axis=1).mean() / (3.0 * params.kT))
        r = cells.report(sim)
        area_dev, volume_dev = max(area_dev, r["area_deviation"]), max(volume_dev, r["volume_deviation"])
    v = state.particle_v.numpy().astype(np.float64)
    drift = float(np.abs((mass[:, None] * v).sum(axis=0) - p0).max())
    thermal = math.sqrt(model.particle_count * params.mass * params.kT)
    carried = wp.clone(model.particle_type)
    cells.bounce.label_fluid(carried, model.particle_replica, state.particle_x)
    relabelled = int((carried.numpy() != model.particle_type.numpy()).sum())
    counters = cells.bounce.counters.numpy()
    info = dict(quick=quick, steps=steps, particles=model.particle_count, membrane_vertices=cells.membrane.vertex_count,
                inner_fluid=meta["inner_fluid_count"], coupling_gamma=cells.gamma, dt=params.dt,
                bounces=int(counters[0]), bounce_fallbacks=int(counters[1]), samples=len(t_membrane),
                seconds=round(time.perf_counter() - t0, 1))
    sem = lambda s: float(np.std(s) / math.sqrt(len(s)))  # noqa: E731  (naive: samples are correlated)
    return [
        check("cell-in-fluid", "membrane_temperature_kT", np.mean(t_membrane), 1.0, "k_BT", 0.03,
              standard_error_naive=sem(t_membrane), **info),
        check("cell-in-fluid", "fluid_temperature_kT", np.mean(t_fluid), 1.0, "k_BT", 0.01,
              standard_error_naive=sem(t_fluid), **info),
        check("cell-in-fluid", "relabelled_fluid", relabelled, 0.0, "particles", 0.0, **info),
        check("cell-in-fluid", "momentum_drift", drift / thermal, 0.0, "", 1e-4, **info),
        check("cell-in-fluid", "area_deviation_max", area_dev, 0.0, "", 0.01, **info),
        check("cell-in-fluid", "volume_deviation_max", volume_dev, 0.0, "", 0.01, **info),
    ]
