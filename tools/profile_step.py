"""Per-kernel GPU time of one time step of a scene (Warp's CUDA activity timing), uncaptured.

Usage:
    python3 tools/profile_step.py scenes/dld_rbc.toml --device cuda:0 --warmup 400 --steps 100 [-o KEY=VALUE ...]

Builds the scene, runs ``--warmup`` steps, then times ``--steps`` steps one by one with
``wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_MEMCPY | wp.TIMING_MEMSET)`` and prints, per
kernel (or copy), the GPU milliseconds per step, the launches per step and the share of the total,
as a Markdown table, plus one JSON line. Kernels only: the host's launch overhead, which captured
graphs remove, is not in these numbers.
"""
import argparse
import collections
import datetime
import json
import sys

import warp as wp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--warmup", type=int, default=400)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("-o", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    from warpdld.cli import tool_device

    args.device = tool_device(args.device, "profile_step")
    from warpdld.builder import build
    from warpdld.scene import load_scene
    from warpdld.simulation import Simulation

    wp.config.quiet = True
    if not wp.get_device(args.device).is_cuda:
        print(f"profile_step: --device: got {args.device}, expected a CUDA device (CUDA activity timing)",
              file=sys.stderr)
        return 2
    scene = load_scene(args.scene, args.overrides)
    model, state, walls, meta = build(scene, args.device)
    sim = Simulation(model, state, meta["params"], device=args.device, seed=scene.run.seed, walls=walls,
                     cells=meta["cells"])
    for _ in range(args.warmup):
        sim.step()
    wp.synchronize_device(args.device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_MEMCPY | wp.TIMING_MEMSET)
    for _ in range(args.steps):
        sim.step()
    results = wp.timing_end()
    per_name = collections.defaultdict(lambda: [0.0, 0])
    for r in results:
        per_name[r.name][0] += r.elapsed
        per_name[r.name][1] += 1
    total = sum(v[0] for v in per_name.values())
    name = wp.get_device(args.device).name
    print(f"{datetime.date.today()}  {name}  warp {wp.config.version}  {model.particle_count} particles  "
          f"command: python3 {' '.join(sys.argv)}")
    print("| kernel | ms/step | launches/step | share |\n|---|---|---|---|")
    for k, (ms, count) in sorted(per_name.items(), key=lambda kv: -kv[1][0]):
        print(f"| {k} | {ms / args.steps:.4f} | {count / args.steps:.1f} | {100 * ms / total:.1f} % |")
    print(f"| total | {total / args.steps:.4f} | | |")
    print(json.dumps({"scene": args.scene, "device_name": name, "particles": model.particle_count,
                      "steps": args.steps, "gpu_ms_per_step": total / args.steps,
                      "kernels_ms_per_step": {k: v[0] / args.steps for k, v in per_name.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
