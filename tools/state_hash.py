"""Fingerprint of a scene's state after N steps: the check that a refactor of a kernel is bitwise neutral.

    python3 tools/state_hash.py scenes/dld_rbc.toml 300 [--device cpu] [-o KEY=VALUE ...]

Builds the scene (no flow-only pre-run), runs N steps of ``Simulation.run`` at ``run.seed`` and prints
one JSON line: the sha1 of the particle positions and velocities (float32 bytes), the bounce counters
of a scene with cells, and the wall time. Run it at two commits on the same device: equal hashes mean
the same bits. Session 24: 300 steps of dld_rbc on the CPU gave 5dabc1384edd (first 12 hex digits)
before and after the bounce's triangle-side search and the membrane-pair split, with 355 bounces.
"""
import argparse
import hashlib
import json
import sys
import time

import warp as wp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("steps", type=int)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("-o", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    if args.steps < 1:
        print(f"state_hash: steps: got {args.steps}, expected an integer >= 1", file=sys.stderr)
        return 2
    wp.config.quiet = True
    from warpdld.builder import build
    from warpdld.cli import tool_device
    from warpdld.scene import load_scene
    from warpdld.simulation import Simulation

    device = tool_device(args.device, "state_hash")
    scene = load_scene(args.scene, args.overrides)
    model, state, walls, meta = build(scene, device)
    sim = Simulation(model, state, meta["params"], device=device, seed=scene.run.seed, walls=walls,
                     cells=meta["cells"])
    t0 = time.perf_counter()
    sim.run(args.steps)
    wp.synchronize_device(device)
    seconds = time.perf_counter() - t0
    x, v = state.particle_x.numpy(), state.particle_v.numpy()
    cells = meta["cells"]
    print(json.dumps({"scene": args.scene, "steps": args.steps, "device_name": wp.get_device(device).name,
                      "sha1_x_v": hashlib.sha1(x.tobytes() + v.tobytes()).hexdigest(),
                      "bounce_counters": cells.bounce.counters.numpy().tolist() if cells is not None else None,
                      "seconds": round(seconds, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
