"""Flow-only DLD cell: develop the flow through the gap and print the first-stream width 2β.

Chien et al. (Fig. 1b, after Inglis 2006): of the flux through the gap, the stream next to the post of
width β carries the fraction ε = Δλ/λ; a cell larger than 2β is displaced. This script does what the
run job does for its flow summary, by hand: build the scene, sample the gap plane every 10 steps once
the flow has developed, then integrate the flux profile.

    python3 examples/flow_two_beta.py                  # the paper's cell (Δλ = 2.4 µm): a GPU job
    python3 examples/flow_two_beta.py --quick --device cpu   # a small coarse cell, seconds, noisy
"""
import argparse

import numpy as np

import warpdld

# a 10.5 µm DLD cell in a coarse fluid: the same code path at a size a CPU runs in seconds
QUICK = ["geometry.spacing_um=10.5", "geometry.post_diameter_um=7.5", "geometry.height_um=4.0",
         "geometry.row_shift_um=0.72", "fluid.number_density_per_um3=3.0", "fluid.cutoff_um=1.5"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small coarse DLD cell (CPU, seconds)")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--develop", type=int, default=0, help="steps before sampling (default: 2 viscous times)")
    ap.add_argument("--sample", type=int, default=0, help="steps of sampling (default: as --develop)")
    args = ap.parse_args()

    scene = warpdld.load_scene("default", QUICK if args.quick else ["geometry.row_shift_um=2.4"])
    model, state, walls, meta = warpdld.build(scene, args.device, initial_flow=True)
    # walls, reflections and the drive join the step
    sim = warpdld.Simulation(model, state, meta["params"], device=args.device, seed=scene.run.seed, walls=walls)
    viscous = int(meta["report"]["steps_per_viscous_time_G2_over_nu"])
    develop = args.develop or 2 * viscous
    sample = args.sample or develop
    gap = walls.gap_sampler(10, start_step=develop)
    sim.add_sampler("gap", gap)  # sampled inside Simulation.step from step `develop` on
    sim.run(develop + sample)

    g = scene.geometry
    profile = warpdld.gap_profile(gap.field())
    fraction = g.row_shift_um / g.spacing_um
    beta = warpdld.first_stream_width(profile.edges_um, profile.flux * np.diff(profile.edges_um), fraction)
    print(f"DLD cell λ = {g.spacing_um} µm, G = {g.gap_um} µm, Δλ = {g.row_shift_um} µm, "
          f"{sim.step_count} steps ({develop} developing, {sample} sampled)")
    print(f"2β = {2 * beta:.3f} µm  (parabolic profile, Inglis: "
          f"{warpdld.inglis_critical_diameter(g.gap_um, fraction):.3f} µm)")


if __name__ == "__main__":
    main()
