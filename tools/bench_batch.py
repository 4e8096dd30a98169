"""Throughput of batched replicas (``warpdld.batch``): particle-steps/s and post rows per hour for R
replicas of a DLD cell scene on one device, against R = 1 in the same call.

Usage:
    python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 1 4 16 64 --steps 2000
    python3 tools/bench_batch.py scenes/dld_rbc.toml --device cpu --replicas 1 2 --steps 10 --warmup 2
    python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 16 --viscosity-ratios 1 5
    python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 8 16 --frozen 8

The replicas are the scene at ``--seeds`` different seeds (each built as its run alone starts it,
without the flow-only pre-run: throughput, not physics), cycled to R; distinct seeds make the
replicas need their Verlet rebuilds at different steps, as a sweep's points do. ``--viscosity-ratios``
gives seed k the contrast C of entry k mod their count (a batch of mixed C: the contrast branch of
the force pass and heavier cytosol in some replicas; default the scene's C for all; R = 1 is seed 0,
the first entry's C, so the "vs 1 replica" ratio includes the contrast branch's cost). ``--frozen K``
freezes the last K replicas of each batch larger than K after the warm-up (``Batch.freeze``, as a
sweep does to its decided points): R with K frozen against R − K shows what a frozen replica still
costs. Per R: build the batch, run ``--warmup`` steps, at least one graph block (compilation, graph
capture), then time ``--steps`` steps with a device sync at both ends; particle-steps count the active
replicas' particles. On CUDA the batch's device memory (Warp's memory pool, after the warm-up) is reported too:
how many replicas fit on a card. Rows per hour = active replicas × 3600 × steps/s
÷ steps per post passage (the run job's number for the scene: λ/(U_ave dt)). Prints one JSON line
per R and a Markdown table with card, date and command, for docs/benchmarks.md.
"""
import argparse
import datetime
import json
import platform
import sys
import time

import warp as wp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--replicas", type=int, nargs="+", default=[1, 4, 16, 64])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--viscosity-ratios", type=float, nargs="+", default=[])
    ap.add_argument("--frozen", type=int, default=0)
    ap.add_argument("-o", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    from warpdld.cli import tool_device

    args.device = tool_device(args.device, "bench_batch")
    for key, value in (("--steps", args.steps), ("--seeds", args.seeds), ("--replicas", min(args.replicas))):
        if value <= 0:
            print(f"bench_batch: {key}: got {value}, expected > 0", file=sys.stderr)
            return 2
    if args.frozen < 0:
        print(f"bench_batch: --frozen: got {args.frozen}, expected >= 0", file=sys.stderr)
        return 2
    if args.seeds < len(args.viscosity_ratios):
        print(f"bench_batch: --seeds: got {args.seeds}, expected >= {len(args.viscosity_ratios)} (one seed per "
              "--viscosity-ratios entry at least)", file=sys.stderr)
        return 2
    wp.config.quiet = True
    from warpdld.batch import Batch, ReplicaRun, _check_batchable
    from warpdld.errors import InputError
    from warpdld.builder import build_run
    from warpdld.scene import load_scene
    from bench_scene import passages  # the script's own folder is on sys.path

    runs = []
    contrasts = [[f"cells.viscosity_ratio={c}"] for c in args.viscosity_ratios] or [[]]
    try:
        for seed in range(args.seeds):
            scene = load_scene(args.scene, [*args.overrides, f"run.seed={seed}", *contrasts[seed % len(contrasts)]])
            model, state, walls, meta = build_run(scene, args.device)
            runs.append(ReplicaRun(scene, model, state, walls, meta, None))
        _check_batchable(runs)
    except InputError as e:
        print(f"bench_batch: {e}", file=sys.stderr)
        return 2
    pooled = wp.get_device(args.device).is_cuda and wp.is_mempool_enabled(args.device)
    rows = []
    for R in args.replicas:
        used_before = wp.get_mempool_used_mem_current(args.device) if pooled else 0
        try:
            batch = Batch([runs[k % len(runs)] for k in range(R)], args.device)
            sim = batch.sim
            sim.run(max(args.warmup, sim.graph_steps))  # at least one block: the graph is captured untimed
        except (RuntimeError, MemoryError) as e:  # a batch too large for the card: say so, measure the others
            batch = sim = None
            rows.append({"replicas": R, "device": args.device, "device_name": wp.get_device(args.device).name,
                         "error": f"{type(e).__name__}: {e}"})
            print(json.dumps(rows[-1]), flush=True)
            continue
        memory = (wp.get_mempool_used_mem_current(args.device) - used_before) / 2**30 if pooled else None
        frozen = args.frozen if R > args.frozen else 0
        for r in range(R - frozen, R):
            batch.freeze(r)
        wp.synchronize_device(args.device)
        builds = sim.neighbours.builds
        t0 = time.perf_counter()
        sim.run(args.steps)
        wp.synchronize_device(args.device)
        seconds = time.perf_counter() - t0
        rate = args.steps / seconds
        per = passages(runs[0].scene, runs[0].meta, rate)
        active = sum(len(batch.replica_particles(r)) for r in range(R - frozen))
        rows.append({"replicas": R, "frozen": frozen, "device": args.device,
                     "device_name": wp.get_device(args.device).name,
                     "particles": sim.model.particle_count, "active_particles": active, "steps": args.steps,
                     "seconds": seconds,
                     "steps_per_s": rate, "particle_steps_per_s": rate * active,
                     "steps_per_post_passage": per["steps_per_post_passage"],
                     "rows_per_hour": (R - frozen) * per["post_passages_per_hour"],
                     "list_builds": sim.neighbours.builds - builds,
                     "substeps": batch.substeps, "batch_memory_gib": memory,
                     "viscosity_ratios": sorted({r.scene.cells.viscosity_ratio for r in batch.runs})})
        print(json.dumps(rows[-1]), flush=True)
        del batch, sim
    base = rows[0].get("rows_per_hour") if rows[0]["replicas"] == 1 else None
    print(f"{datetime.date.today()}  {rows[0]['device_name']}  warp {wp.config.version}  python "
          f"{platform.python_version()}  command: python3 {' '.join(sys.argv)}")
    print("| replicas | frozen | particles | steps/s | particle-steps/s | post rows per hour | vs 1 replica | "
          "list builds | memory [GiB] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['replicas']} | — | — | — | — | — | — | — | {r['error'][:60]} |")
            continue
        ratio = f"{r['rows_per_hour'] / base:.3g}×" if base else "—"
        print(f"| {r['replicas']} | {r['frozen']} | {r['particles']} | {r['steps_per_s']:.4g} | "
              f"{r['particle_steps_per_s']:.4g} | {r['rows_per_hour']:.4g} | {ratio} | {r['list_builds']} | "
              f"{'—' if r['batch_memory_gib'] is None else format(r['batch_memory_gib'], '.3g')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
