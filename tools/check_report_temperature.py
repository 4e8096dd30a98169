"""The report temperature (``driver.thermal_kinetic``) of a flowing DLD cell's outer fluid, about its
mean velocity (the flow's profile counted as heat) and about the local mean of bins of several sizes:
the bins must read k_BT where the plain estimate reads the profile too, and small bins must not bias it
(SDPD's short-range velocity correlations would show there).

Usage:
    python3 tools/check_report_temperature.py [--density 3.0] [--samples 12] [--every 25] [--device cpu]

The cell is ``scenes/dld_rbc.toml`` made small as the tests make it (λ = 16 µm, D = 5 µm, cutoff 1.5 µm;
the scene's Δλ = 2.4 µm and u_max), after a 400-step flow-only pre-run; one sample every ``--every``
steps. Prints mean ± standard error per estimate.
"""
import argparse
import sys

import numpy as np
import warp as wp

BINS_UM = (0.5, 1.0, 2.0, 4.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=3.0, help="particles per µm³")
    ap.add_argument("--samples", type=int, default=12)
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    for key, value in (("--density", args.density), ("--samples", args.samples), ("--every", args.every)):
        if value <= 0:
            print(f"check_report_temperature: {key}: got {value}, expected > 0", file=sys.stderr)
            return 2
    wp.config.quiet = True
    import tempfile

    from warpdld.batch import build_replica
    from warpdld.driver import thermal_kinetic
    from warpdld.kernels.particle_types import FLUID_OUTER
    from warpdld.scene import load_scene
    from warpdld.simulation import Simulation

    tiny = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=5.0", f"fluid.number_density_per_um3={args.density}",
            "fluid.cutoff_um=1.5", "cells.center_um=[0.0,8.0,5.0]", "flow.prerun_steps=400", "output.usd=false"]
    with tempfile.TemporaryDirectory() as flows:
        run = build_replica(load_scene("scenes/dld_rbc.toml", tiny), args.device, flows, log=lambda m: None)
    sim = Simulation(run.model, run.state, run.meta["params"], device=args.device, seed=run.scene.run.seed,
                     cells=run.meta["cells"], walls=run.walls)
    params, m = run.meta["params"], sim.model
    estimates = {"about the mean velocity": [], **{f"{b:g} µm bins": [] for b in BINS_UM}}
    for _ in range(args.samples):
        sim.run(args.every)
        outer = m.particle_type.numpy() == FLUID_OUTER  # read each time: the cell reordering permutes
        v = sim.state.particle_v.numpy()[outer].astype(np.float64)
        x = sim.state.particle_x.numpy()[outer].astype(np.float64)
        mass = m.particle_mass.numpy()[outer].astype(np.float64)
        estimates["about the mean velocity"].append(thermal_kinetic(v, mass) / params.kT)
        for b in BINS_UM:
            estimates[f"{b:g} µm bins"].append(thermal_kinetic(v, mass, x, m.box_lengths, b) / params.kT)
    print(f"outer fluid: {int(outer.sum())} particles, mean v_x / thermal speed "
          f"{v[:, 0].mean() / np.sqrt(params.kT / params.mass):.3f}, {args.samples} samples every {args.every} steps")
    for name, a in estimates.items():
        print(f"  T / k_BT {name}: {np.mean(a):.4f} ± {np.std(a) / np.sqrt(len(a)):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
