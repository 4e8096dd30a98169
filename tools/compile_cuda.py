"""Compiles, on a machine with no GPU, every Warp module that a scene's run loads, for a CUDA architecture.

Usage:
    python3 tools/compile_cuda.py [SCENE ...] [--arch 90] [--cache DIR] [--steps 3]

Warp ships NVRTC inside its own library, so CUDA code generation and compilation need no driver: this
finds the CUDA compile errors (a tile API used wrongly, a type that only the CUDA code path checks)
that a GPU run would meet, before any GPU time is spent. Each scene (default: the flow-only and the
RBC cell) is built on the CPU (a DLD cell at a tiny size, with the same kernel variants: the
``wp.static`` flags follow the scene's kinds of particles) and stepped, so that its unique-module
kernels exist; then every Warp module then known (the package's kernel files, the scenes' unique
kernels, Warp's own utilities) is compiled for ``sm_ARCH``. ``--cache DIR`` writes the CUDA binaries
in Warp's kernel-cache layout, under ``DIR/<warp version>/`` where ``WARP_CACHE_PATH=DIR`` makes
Warp look (a GPU machine then reuses them; a module whose hash differs there is compiled there as
usual). Prints one line per failing module, a JSON summary, and exits 1 when any module failed to
compile.
"""
import argparse
import concurrent.futures
import importlib
import json
import os
import pkgutil
import sys
import tempfile
import time
from pathlib import Path

import warp as wp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout's warpdld, not an installed copy
# a 16 µm DLD cell at 3 particles/µm³: the paper scene's kinds of particles and kernel variants, small
TINY = ["geometry.spacing_um=16.0", "geometry.post_diameter_um=5.0", "geometry.row_shift_um=2.0",
        "fluid.number_density_per_um3=3.0", "fluid.cutoff_um=1.5", "cells.center_um=[0.0,8.0,5.0]",
        "flow.prerun_steps=60", "output.usd=false"]


def exercise(scene_path: str, steps: int):
    """Build the scene on the CPU and step it, so that its factory-made kernels exist: a DLD cell at a
    tiny size (same kinds of particles, so the same kernel variants), other scenes as they are."""
    from warpdld.builder import build_simulation
    from warpdld.scene import load_scene

    scene = load_scene(scene_path)
    if scene.geometry.kind == "dld":
        scene = load_scene(scene_path, TINY if scene.cells.count else TINY[:5])
    build_simulation(scene, "cpu").run(steps)


def import_all():
    """Import the package's modules and its kernel files (``warpdld.__path__`` also holds the checkout
    root, for ``warpdld.kernels``: walk the two folders alone)."""
    import warpdld
    import warpdld.kernels

    for folder, prefix in ((Path(warpdld.__file__).parent, "warpdld."),
                           (Path(warpdld.kernels.__file__).parent, "warpdld.kernels.")):
        for info in pkgutil.walk_packages([str(folder)], prefix):
            if not info.name.endswith("__main__"):
                importlib.import_module(info.name)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=[str(ROOT / "scenes/dld_flow.toml"),
                                                  str(ROOT / "scenes/dld_rbc.toml")])
    ap.add_argument("--arch", type=int, default=90, help="CUDA compute capability (90: H100, H200)")
    ap.add_argument("--cache", default=None, help="kernel cache directory to write (default: a temporary one)")
    ap.add_argument("--steps", type=int, default=3)
    args = ap.parse_args(argv)
    for s in args.scenes:
        if not Path(s).is_file():
            print(f"compile_cuda: scene: got {s!r}, expected an existing scene file", file=sys.stderr)
            return 2
    wp.config.quiet = True
    wp.init()
    import warpdld

    import_all()
    for s in args.scenes:
        exercise(s, args.steps)  # CPU kernels from the usual cache
    # WARP_CACHE_PATH=DIR makes Warp (>= 1.20) read DIR/<version>/, so the binaries go there
    wp.config.kernel_cache_dir = os.path.join(args.cache or tempfile.mkdtemp(prefix="warpdld-cuda-"),
                                              wp.config.version)
    os.makedirs(wp.config.kernel_cache_dir, exist_ok=True)

    from warp._src.context import user_modules

    # longest first (LPT), so the slowest NVRTC job does not start last: a module that inlines functions of
    # other modules (membrane_forces: half of the total) compiles longest, then the ones with most source
    def weight(module):
        return len(module.references), sum(len(k.adj.source) for k in module.kernels.values())

    modules = sorted(((name, m) for name, m in user_modules.items() if m.kernels), key=lambda nm: weight(nm[1]),
                     reverse=True)

    def compile_one(item):
        name, module = item
        try:
            module._compile(None, output_arch=args.arch)
            return name, None
        except Exception as e:  # report every failing module, not only the first
            return name, (str(e).strip().splitlines() or [type(e).__name__])[0]

    # Warp generates code under a lock and runs NVRTC outside it: threads compile modules side by side
    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        results = list(pool.map(compile_one, modules))
    results.sort()
    failed = [name for name, error in results if error is not None]
    for name, error in results:
        if error is not None:
            print(f"FAILED {name}: {error}")
    compiled = len(results) - len(failed)
    summary = {"arch": args.arch, "modules_compiled": compiled, "failed": failed,
               "seconds": round(time.perf_counter() - t0, 1), "warp": wp.config.version,
               "warpdld_path": str(Path(warpdld.__file__).parent), "cache": wp.config.kernel_cache_dir}
    print(json.dumps(summary))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
