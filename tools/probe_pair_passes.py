"""Where the SDPD pair passes of a scene with a cell spend their time (CUDA activity timing).

    python3 tools/probe_pair_passes.py scenes/dld_rbc.toml --device cuda:0 [--warmup 60] [--repeat 50]
    python3 tools/probe_pair_passes.py scenes/dld_flow.toml --device cuda:0   # the same rows without a cell

On an H100 (session 24) the force pass took 0.310 ms per step with the paper's cell against 0.145 ms
in the same DLD cell without it, and the density pass 0.095 against 0.059, on the same particles and
list lengths (docs/benchmarks.md). Since then the membrane vertices' coupling runs as one thread per
pair (``membrane_pair_forces``, then ``sum_membrane_pair_forces``) instead of one thread per vertex
inside the force pass, and (session 25, after the probe showed the coupling branch inside the pair
loop costing 0.10 of the pass's 0.30 ms) the fluid side runs after the pass (``fluid_membrane_forces``,
rows with membrane entries only). Session 26: looping over whole rows to find the vertex
entries, the fluid side cost 0.16 ms; the list now keeps them in the back part of each row
(``build_verlet_list``), so the density and force passes read fluid and walls only and the fluid side
vertices only (0.084 ms), and the rows with vertices are compacted into consecutive threads. This
times, on the state after ``--warmup`` steps, the scene's own density and force kernels launched over
all particles and over the fluid and walls only, and the three coupling kernels. The same rows of the flow-only scene (no
cell: the coupling's rows are left out) are the baseline measured the same way: in
session 25 the probe's density pass on the cell scene read 0.079 ms where the step profile read 0.097,
so only rows of one method compare. Outputs go to scratch arrays; the numbers are timings only, not
physics. Prints a Markdown table and one JSON line.
"""
import argparse
import json
import sys

import warp as wp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--warmup", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args(argv)
    wp.config.quiet = True
    from warpdld.builder import build
    from warpdld.kernels.sdpd_forces import fluid_membrane_forces, membrane_pair_forces, sum_membrane_pair_forces
    from warpdld.scene import load_scene
    from warpdld.simulation import Simulation

    if not wp.get_device(args.device).is_cuda:
        print(f"probe_pair_passes: --device: got {args.device}, expected a CUDA device", file=sys.stderr)
        return 2
    scene = load_scene(args.scene, [])
    model, state, walls, meta = build(scene, args.device)
    sim = Simulation(model, state, meta["params"], device=args.device, seed=scene.run.seed, walls=walls,
                     cells=meta["cells"])
    for _ in range(args.warmup):
        sim.step()
    m, nb = sim.model, sim.neighbours
    n, first = m.particle_count, sim.membrane_first
    density_out = (wp.zeros(n, dtype=float, device=args.device), wp.zeros(n, dtype=wp.vec2, device=args.device))
    force_out = (wp.zeros(n, dtype=wp.vec3, device=args.device), wp.zeros(n, dtype=wp.vec3, device=args.device))

    def density(kernel, dim, membrane_first):
        wp.launch(kernel, dim, inputs=sim._density_inputs(membrane_first), outputs=list(density_out),
                  device=args.device)

    def force(kernel, dim, membrane_first):
        wp.launch(kernel, dim, inputs=sim._force_inputs(membrane_first), outputs=list(force_out), device=args.device)

    pairs = wp.zeros((nb.index.shape[0], n - first), dtype=wp.vec3, device=args.device)

    def vertex_pairs():
        wp.launch(membrane_pair_forces, pairs.shape, inputs=sim._membrane_pair_inputs(), outputs=[pairs],
                  device=args.device)

    def fluid_side():
        wp.launch(fluid_membrane_forces, first, inputs=sim._fluid_membrane_inputs(), outputs=[force_out[0]],
                  device=args.device)

    def vertex_sums():
        wp.launch(sum_membrane_pair_forces, pairs.shape[1],
                  inputs=[m.particle_replica, m.replica_active, first, nb.count, pairs], outputs=list(force_out),
                  device=args.device)

    count, back = nb.count.numpy(), nb.membrane_entries.numpy()
    variants = {
        "density, scene's kernel, all particles": lambda: density(sim._density_kernel, n, first),
        "density, scene's kernel, fluid and walls only": lambda: density(sim._density_kernel, first, first),
        "force, scene's kernel, all particles": lambda: force(sim._force_kernel, n, first),
        "force, scene's kernel, fluid and walls only": lambda: force(sim._force_kernel, first, first),
    }
    if first < n:  # a scene with cells: the coupling's kernels
        variants.update({"fluid_membrane_forces (fluid side of the coupling)": fluid_side,
                         "membrane_pair_forces (one thread per vertex-list entry)": vertex_pairs,
                         "sum_membrane_pair_forces": vertex_sums})
    rows = {}
    for name, launch in variants.items():
        launch()  # load the module outside the timing
        wp.synchronize_device(args.device)
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        for _ in range(args.repeat):
            launch()
        results = wp.timing_end()
        rows[name] = sum(r.elapsed for r in results) / args.repeat
    print(f"{wp.get_device(args.device).name}, {n} particles ({n - first} membrane vertices), list capacity "
          f"{nb.capacity}; the fluid's rows: longest front part (fluid and walls) {int(count[:first].max())}, mean "
          f"{float(count[:first].mean()):.1f}, longest back part (vertices) {int(back.max())}, "
          f"{int((back > 0).sum())} rows with one; command: python3 {' '.join(sys.argv)}")
    print("| launch | ms |\n|---|---|")
    for name, ms in rows.items():
        print(f"| {name} | {ms:.4f} |")
    print(json.dumps({"scene": args.scene, "device_name": wp.get_device(args.device).name, "ms": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
