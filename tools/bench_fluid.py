"""Particle-steps per second of a periodic SDPD fluid (density 9 µm⁻³, production parameters).

Usage:
    python3 tools/bench_fluid.py --device cuda --n 1e5 1e6 --steps 400
    python3 tools/bench_fluid.py --device cpu --n 2e4 --steps 40 --modes list list+reorder

Modes (the ablation of docs/benchmarks.md):
    rebuild-every-step   Verlet list with skin 0, rebuilt every step: the cost of a grid query
                         every step (build + list + density + forces + integrate)
    list                 skin 0.2 µm, rebuilt on the skin/2 displacement criterion, arrays in
                         creation (lattice) order
    list+reorder         as list, particle arrays permuted into cell-list order at rebuilds
    list+reorder+graph   as list+reorder, blocks of 50 steps captured in one CUDA graph (rebuild by
                         wp.capture_if on the device flag, inside the graph); CUDA only
``--friction-scheme midpoint`` steps the friction by the split midpoint scheme (``fluid.FRICTION_SCHEMES``)
at ``--friction-courant`` (default: the production value); the rows then hold ``friction_scheme`` and
``steps_per_s`` to compare the cost of a step with DPD-VV's.
Prints one JSON line per (N, mode) and a Markdown table.
"""
import argparse
import dataclasses
import datetime
import json
import platform
import sys
import time

import warp as wp

from warpdld.fluid import choose_parameters
from warpdld.model import lattice_lengths, make_fluid_box
from warpdld.validate.fluid import make_simulation

MODES = ("rebuild-every-step", "list", "list+reorder", "list+reorder+graph")


def bench(n_target: float, mode: str, device: str, steps: int, warmup: int, friction_scheme: str = "vv",
          friction_courant: float = 0.0) -> dict:
    params, _, _ = choose_parameters(friction_scheme=friction_scheme,
                                     **({"friction_courant": friction_courant} if friction_courant else {}))
    if mode == "rebuild-every-step":
        params = dataclasses.replace(params, skin=0.0)
    m = int(round(n_target ** (1.0 / 3.0)))
    model, state = make_fluid_box(lattice_lengths((m, m, m), params.number_density), params, device=device,
                                  seed=1)
    sim = make_simulation(model, state, params, device=device, seed=2, cell_reorder="reorder" in mode,
                          graph_steps=50 if mode.endswith("graph") else 0)
    sim.run(max(warmup, sim.graph_steps))  # at least one block: the graph is captured untimed
    wp.synchronize_device(device)
    builds0 = sim.neighbours.builds
    t0 = time.perf_counter()
    sim.run(steps)
    wp.synchronize_device(device)
    elapsed = time.perf_counter() - t0
    count = sim.neighbours.count.numpy()
    return {"n": model.particle_count, "mode": mode, "device": str(wp.get_device(device)),
            "device_name": wp.get_device(device).name, "steps": steps, "seconds": elapsed,
            "particle_steps_per_s": model.particle_count * steps / elapsed,
            "list_rebuilds": sim.neighbours.builds - builds0,
            "mean_list_length": float(count.mean()), "cutoff_um": params.cutoff, "skin_um": params.skin,
            "dt": params.dt, "friction_scheme": params.friction_scheme,
            "friction_rate_dt": params.friction_rate * params.dt, "steps_per_s": steps / elapsed}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--n", nargs="+", type=float, default=[1e5, 1e6])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=40)
    ap.add_argument("--modes", nargs="+", default=None, choices=MODES)
    ap.add_argument("--friction-scheme", default="vv", choices=("vv", "midpoint"))
    ap.add_argument("--friction-courant", type=float, default=0.0, help="friction_rate · dt (0: production)")
    a = ap.parse_args(argv)
    from warpdld.cli import tool_device

    a.device = tool_device(a.device, "bench_fluid")
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    modes = a.modes or [m for m in MODES if wp.get_device(a.device).is_cuda or not m.endswith("graph")]
    rows = []
    for n in a.n:
        for mode in modes:
            r = bench(n, mode, a.device, a.steps, a.warmup, friction_scheme=a.friction_scheme,
                      friction_courant=a.friction_courant)
            rows.append(r)
            print(json.dumps(r), flush=True)
    print(f"\n{datetime.date.today()}  {rows[0]['device_name']}  warp {wp.__version__}  "
          f"python {platform.python_version()}  command: python3 tools/bench_fluid.py {' '.join(sys.argv[1:])}")
    print("| N | mode | particle-steps/s | mean list length |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']} | {r['mode']} | {r['particle_steps_per_s']:.3e} | {r['mean_list_length']:.1f} |")


if __name__ == "__main__":
    sys.exit(main())
