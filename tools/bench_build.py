"""Seconds from a scene to its first step (``builder.build_simulation``: fluid blocks, walls, the cell
relaxed and placed), with an empty result cache and again with the cache the first build filled.

Usage:
    python3 tools/bench_build.py scenes/dld_rbc.toml --device cpu -o geometry.spacing_um=16.0 ...

Each build runs in a fresh process (no in-memory cache) against one temporary ``$WARPDLD_CACHE``; the
flow-only pre-run is not part of ``build_simulation`` (the run job caches it separately), so what a
second build saves is the fluid blocks' equilibration and the cell's relaxation. Prints one JSON line
per build and a Markdown row with card, date and command, for docs/benchmarks.md.
"""
import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_ONE_BUILD = """
import json, sys, time
sys.path.insert(0, {root!r})
import warp as wp
wp.config.quiet = True
wp.init()
from warpdld.builder import build_simulation
from warpdld.scene import load_scene
scene = load_scene({scene!r}, {overrides!r})
t0 = time.perf_counter()
sim = build_simulation(scene, {device!r})
wp.synchronize_device({device!r})
print(json.dumps({{"seconds": time.perf_counter() - t0, "particles": int(sim.model.particle_type.shape[0])}}))
"""


def one_build(scene: str, device: str, overrides: list[str], cache: str) -> dict:
    code = _ONE_BUILD.format(root=str(ROOT), scene=scene, overrides=overrides, device=device)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "WARPDLD_CACHE": cache})
    if out.returncode != 0:
        sys.exit(f"bench_build: the build failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("-o", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = ap.parse_args(argv)
    if not Path(args.scene).is_file():
        print(f"bench_build: scene: got {args.scene!r}, expected an existing scene file", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="warpdld-bench-build-") as cache:
        cold = one_build(args.scene, args.device, args.overrides, cache)
        warm = one_build(args.scene, args.device, args.overrides, cache)
    for name, row in (("empty cache", cold), ("cache filled", warm)):
        print(json.dumps({"scene": args.scene, "device": args.device, "build": name, **row}))
    card = platform.processor() or platform.machine()
    command = "python3 tools/bench_build.py " + " ".join(sys.argv[1:] if argv is None else argv)
    print(f"| {datetime.date.today()} | {card}, {os.cpu_count()} cores | {args.device} | {cold['particles']} | "
          f"{cold['seconds']:.1f} s | {warm['seconds']:.1f} s | {cold['seconds'] / warm['seconds']:.1f}× | "
          f"`{command}` |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
