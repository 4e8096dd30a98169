"""Steps per second of a scene's full time step (walls, drive, cells included), as the run job takes it.

Usage:
    python3 tools/bench_scene.py scenes/dld_rbc.toml scenes/dld_flow.toml --device cuda:0 --steps 4000
    python3 tools/bench_scene.py scenes/dld_rbc.toml --device cpu --steps 20 --warmup 5
    python3 tools/bench_scene.py scenes/dld_flow.toml scenes/dld_rbc.toml --skin 0.1 0.15 0.2

Per scene: build, run ``--warmup`` steps, then time ``--steps`` steps of ``Simulation.run`` (captured
blocks on CUDA) with a device sync at both ends. Prints one JSON line per scene (steps/s,
particle-steps/s, particles, membrane vertices, list builds during the timed steps, steps per post
passage of the run job's derived numbers and post passages per hour) and a Markdown table with card,
date and command, for docs/benchmarks.md. Compare scenes or versions only within one call (same card).
``--skin`` times each scene at each Verlet-list skin [µm] instead of the chooser's (0.2): the list stays
exact at any skin (a rebuild when a particle has moved skin/2), so the skin trades the pair passes'
rejected entries against rebuilds, a speed choice only.
"""
import argparse
import datetime
import json
import platform
import sys
import time

import warp as wp


def bench(path: str, device: str, steps: int, warmup: int, overrides, skin: float = 0.0) -> dict:
    import dataclasses

    from warpdld.builder import build
    from warpdld.scene import load_scene
    from warpdld.simulation import Simulation

    scene = load_scene(path, overrides)
    model, state, walls, meta = build(scene, device)
    params = dataclasses.replace(meta["params"], skin=float(skin)) if skin > 0.0 else meta["params"]
    sim = Simulation(model, state, params, device=device, seed=scene.run.seed, walls=walls, cells=meta["cells"])
    sim.run(max(warmup, sim.graph_steps))  # at least one block: the graph is captured untimed
    wp.synchronize_device(device)
    builds = sim.neighbours.builds
    t0 = time.perf_counter()
    sim.run(steps)
    wp.synchronize_device(device)
    seconds = time.perf_counter() - t0
    cells = meta["cells"]
    return {"scene": path, "device": device, "device_name": wp.get_device(device).name, "steps": steps,
            "seconds": seconds, "steps_per_s": steps / seconds,
            "particle_steps_per_s": steps * model.particle_count / seconds, "particles": model.particle_count,
            "membrane_vertices": cells.membrane.vertex_count if cells is not None else 0,
            "list_builds": sim.neighbours.builds - builds, "skin_um": params.skin,
            **passages(scene, meta, steps / seconds)}


def passages(scene, meta, steps_per_s: float) -> dict:
    """Steps per post passage λ/(U_ave dt) with the run job's U_ave (``derived_numbers``: the flow-only
    measurement where the run job has one, else its estimate), and passages per hour at this rate."""
    from warpdld.driver import derived_numbers

    per_passage = float(derived_numbers(scene, meta).get("steps_per_post_passage", 0.0))
    return {"steps_per_post_passage": per_passage,
            "post_passages_per_hour": 3600.0 * steps_per_s / per_passage if per_passage > 0 else 0.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--warmup", type=int, default=400)
    ap.add_argument("-o", dest="overrides", action="append", default=[])
    ap.add_argument("--skin", type=float, nargs="+", default=[0.0],
                    help="Verlet-list skins [µm] to time each scene at (default: the chooser's)")
    args = ap.parse_args(argv)
    from warpdld.cli import tool_device

    args.device = tool_device(args.device, "bench_scene")
    if args.steps <= 0:
        print(f"bench_scene: --steps: got {args.steps}, expected > 0", file=sys.stderr)
        return 2
    if any(not 0.0 <= k < 1.0 for k in args.skin):
        print(f"bench_scene: --skin: got {args.skin}, expected skins in (0, 1) µm (0: the chooser's)", file=sys.stderr)
        return 2
    wp.config.quiet = True
    rows = [bench(p, args.device, args.steps, args.warmup, args.overrides, k) for p in args.scenes for k in args.skin]
    for r in rows:
        print(json.dumps(r))
    print(f"{datetime.date.today()}  {rows[0]['device_name']}  warp {wp.config.version}  python "
          f"{platform.python_version()}  command: python3 {' '.join(sys.argv)}")
    print("| scene | particles | membrane vertices | skin [µm] | steps/s | particle-steps/s | steps per post passage | "
          "post passages per hour | list builds |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['particles']} | {r['membrane_vertices']} | {r['skin_um']:g} | "
              f"{r['steps_per_s']:.4g} | {r['particle_steps_per_s']:.4g} | {r['steps_per_post_passage']:.4g} | "
              f"{r['post_passages_per_hour']:.4g} | {r['list_builds']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
