"""Host time of a batch report's temperatures: 16 replicas × 90 000 particles (synthetic positions in the
paper's 35 × 35 × 10 µm cell, masses 1–2, k_BT = 1), grouped in one pass (``driver.group_thermal_kinetic``)
against a mask and a ``thermal_kinetic`` call per replica, in the same process; both must agree bit for bit.

    python3 tools/bench_report_stats.py [--replicas 16] [--particles 90000] [--repeats 3]
"""
import argparse
import sys
import time

import numpy as np

BOX_UM = (35.0, 35.0, 10.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicas", type=int, default=16)
    ap.add_argument("--particles", type=int, default=90_000, help="per replica")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    for key, value in (("--replicas", args.replicas), ("--particles", args.particles), ("--repeats", args.repeats)):
        if value <= 0:
            print(f"bench_report_stats: {key}: got {value}, expected > 0", file=sys.stderr)
            return 2
    from warpdld.driver import group_thermal_kinetic, thermal_kinetic

    R, rng = args.replicas, np.random.default_rng(0)
    n = R * args.particles
    x = rng.uniform(0.0, 1.0, (n, 3)) * np.asarray(BOX_UM)
    v, mass = rng.normal(size=(n, 3)), rng.uniform(1.0, 2.0, n)
    replica = rng.permutation(np.repeat(np.arange(R), args.particles))  # replicas interleaved, as after reordering
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        grouped = group_thermal_kinetic(v, mass, replica, R, x, BOX_UM)
        t1 = time.perf_counter()
        alone = [thermal_kinetic(v[replica == r], mass[replica == r], x[replica == r], BOX_UM) for r in range(R)]
        t2 = time.perf_counter()
        print(f"grouped {t1 - t0:.3f} s, per replica (masks + calls) {t2 - t1:.3f} s, "
              f"ratio {(t2 - t1) / (t1 - t0):.2f}, equal {np.array_equal(grouped, np.asarray(alone))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
