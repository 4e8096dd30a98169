"""A red blood cell in the DLD cell, stepped from Python until its mode is decided.

Every ``--every`` steps the cell's centroid (unwrapped) is appended to its track and
``warpdld.verdict`` judges it: decided once the cell has crossed ``--rows`` rows (default 2n, n = λ/Δλ;
the mode is then I_d's: DP above 0.8, ZZ below 0.2, IM between) or, earlier, once its lane switches
confirm a zigzag (the rule is documented in docs/cells.md). The script stops there, or at
``--max-steps``. Unlike ``warpdld run``, it puts the cell into a fluid started with the channel profile
rather than into a flow developed by a pre-run: a sketch of the loop, not the job.

    python3 examples/cell_until_verdict.py scenes/dld_rbc.toml     # the paper's setup: a GPU job (hours)
    python3 examples/cell_until_verdict.py --quick --device cpu    # a small coarse cell, seconds
"""
import argparse

import numpy as np

import warpdld

# a 16 µm DLD cell with a 6 µm post in a coarse fluid: the same loop at a size a CPU runs in seconds
QUICK = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=6.0", "geometry.height_um=10.0",
         "geometry.row_shift_um=2.0", "fluid.number_density_per_um3=3.0", "fluid.cutoff_um=1.5",
         "cells.count=1"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="scenes/dld_rbc.toml")
    ap.add_argument("--quick", action="store_true", help="small coarse DLD cell with the RBC (CPU)")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--every", type=int, default=1000, help="steps between verdicts")
    ap.add_argument("--rows", type=int, default=0, help="rows to cross at most (0: 2n)")
    ap.add_argument("--max-steps", type=int, default=10**9)
    args = ap.parse_args()

    scene = warpdld.load_scene("default" if args.quick else args.scene, QUICK if args.quick else [])
    model, state, walls, meta = warpdld.build(scene, args.device, initial_flow=True)
    cells = meta["cells"]
    sim = warpdld.Simulation(model, state, meta["params"], device=args.device, seed=scene.run.seed, walls=walls,
                             cells=cells)
    g = scene.geometry
    post = meta["geometry"].post_centre_um
    dt_s = meta["params"].dt * meta["units"].time_s
    track = [cells.unwrapped_vertices(sim)[0].mean(axis=0)]
    judged = None
    while sim.step_count < args.max_steps:
        sim.run(min(args.every, args.max_steps - sim.step_count))
        track.append(cells.unwrapped_vertices(sim)[0].mean(axis=0))
        xy = np.array(track)
        judged = warpdld.verdict(xy[:, 0], xy[:, 1], post, g.spacing_um, g.row_shift_um, args.rows)
        print(f"step {sim.step_count} (t = {sim.step_count * dt_s * 1e3:.3f} ms): centroid "
              f"({xy[-1, 0]:.3f}, {xy[-1, 1]:.3f}) µm, rows {judged.rows}/{judged.rows_target}, "
              f"lane switches {judged.lane_switches}, mode {judged.mode or '-'}", flush=True)
        if judged.decided:
            break
    if judged is not None and judged.decided:
        d = judged.displacement
        print(f"verdict: {judged.mode} ({judged.reason}) after {judged.rows} rows, I_d = {d.i_d:.3f}")
    else:
        print(f"no verdict after {sim.step_count} steps (--max-steps): the cell has not crossed enough rows")


if __name__ == "__main__":
    main()
