#!/usr/bin/env bash
# Builds, on this (CPU) machine, the ignored folders that the GPU calls carry (tools/device/README.md):
# .gpu/a, .gpu/b (Warp at the version installed here, and trimesh), .gpu/c (Warp's CPU compiler), .gpu-cache (sm_90 binaries of
# every module a run loads), .gpu-old (the old commit of the old-vs-new rows), .gpu-extra (the
# yardstick). Run from the repository root after `python3 -m pip install -e ".[test]"`; about 5 min.
#   bash tools/device/prepare.sh [OLD_COMMIT]
set -euo pipefail
# c7c4761: the step as timed in session 26 on an H100 (2067 steps/s for the paper's cell at its 0.2 µm
# skin, 2309 at 0.1; 2fa18c1, session 25's, gave 1699 in the same call: docs/benchmarks.md)
old=${1:-c7c4761}
ver=$(python3 -c 'import importlib.metadata as m; print(m.version("warp-lang"))')
../shared/tools/gpu-warp-bundle "$ver" 2>&1 | grep -v WARNING
# the bundle leaves out Warp's CPU compiler library, but a GPU build still runs CPU kernels (the
# relaxation of the cell's shape, its time-step bound): .gpu/c carries it (go_0.sh unpacks it)
mkdir -p .gpu/c
xz -T0 -6 -c "$(python3 -c 'import os, warp; print(os.path.dirname(warp.__file__))')/bin/warp-clang.so" > .gpu/c/warp-clang.so.xz
rm -rf .gpu-old && mkdir .gpu-old && git archive "$old" | tar -x -C .gpu-old && rm -rf .gpu-old/docs
git log --oneline -1 "$old" | cut -c1-60 > .gpu-old/COMMIT
# the binaries of both trees: compiled on the card, the old tree's modules overran the old-vs-new
# row's 70 s box and printed nothing (session 25)
tmp=$(mktemp -d)
python3 tools/compile_cuda.py --arch 90 --cache "$tmp" 2>&1 | tail -1
(cd .gpu-old && PYTHONPATH=$PWD python3 tools/compile_cuda.py --arch 90 --cache "$tmp" 2>&1 | tail -1)
rm -rf .gpu-cache && mv "$tmp" .gpu-cache
mkdir -p .gpu-extra && cp ../shared/tools/yardstick_sdpd.py .gpu-extra/
du -sh .gpu/a .gpu/b .gpu/c .gpu-cache .gpu-old .gpu-extra
