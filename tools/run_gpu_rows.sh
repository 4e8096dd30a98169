#!/usr/bin/env bash
# The GPU rows that docs/benchmarks.md and docs/validation.md wait for, in priority order, each
# time-boxed, on one card in one call: HEAD's flow-only and RBC step beside an old commit's, the
# step profiles, where the pair passes spend their time, the batched-replica table (R = 1, 4, 16,
# 64), the graph-capture test, the yardstick, the 1e6-particle fluid step, the cell in fluid at full
# size, batch = alone bitwise on CUDA (225 s in all on an H100 in session 24).
#   tools/run_gpu_rows.sh OUT_DIR [OLD_TREE [YARDSTICK]]
# The time boxes add up to 740 s; go_a.sh cuts the whole at 545 s, so the last rows may not come.
# OLD_TREE: a snapshot of the old commit (git archive c7c4761 | tar -x -C OLD_TREE; its binaries in the cache too, prepare.sh), run with its
# own tools; YARDSTICK: ../shared/tools/yardstick_sdpd.py (copied where ../shared is not reachable).
set -u
out=${1:?usage: tools/run_gpu_rows.sh OUT_DIR [OLD_TREE [YARDSTICK]]}
old=${2:-}
yardstick=${3:-../shared/tools/yardstick_sdpd.py}
mkdir -p "$out"
log=$out/rows.log
quiet() { grep -v -e "^Module" -e "^Warp" -e "^   "; }
{ nvidia-smi --query-gpu=name,driver_version --format=csv; date -u; echo "commit ${WARPDLD_COMMIT:-$(git log --oneline -1 2>/dev/null || cat COMMIT)}"; } | tee "$log"
timeout 75 python3 tools/bench_scene.py scenes/dld_flow.toml scenes/dld_rbc.toml --device cuda:0 --steps 1200 --warmup 150 > "$out/bench_scene.raw" 2>&1
echo "kernel modules: $(grep -c '(compiled)' "$out/bench_scene.raw") compiled, $(grep -c '(cached)' "$out/bench_scene.raw") from the cache" | tee -a "$log"
quiet < "$out/bench_scene.raw" | tail -6 | tee -a "$log"
if [ -n "$old" ]; then
  echo "old tree $old: $(cat "$old/COMMIT" 2>/dev/null)" | tee -a "$log"
  (cd "$old" && PYTHONPATH="${PYTHONPATH%%:*}:$PWD" timeout 70 python3 tools/bench_scene.py scenes/dld_flow.toml scenes/dld_rbc.toml --device cuda:0 --steps 800 --warmup 100 2>&1 | quiet | tail -6) | tee -a "$log"
  # the old tree at the new default skin (0.1 µm since 974b988; c7c4761's bench_scene has --skin)
  (cd "$old" && PYTHONPATH="${PYTHONPATH%%:*}:$PWD" timeout 70 python3 tools/bench_scene.py scenes/dld_flow.toml scenes/dld_rbc.toml --device cuda:0 --steps 800 --warmup 100 --skin 0.1 2>&1 | quiet | tail -3) | tee -a "$log"
fi
# the Verlet-list skin, a speed choice only (session 26, H100: 0.1 µm 1.12× faster than 0.2 on both
# DLD scenes; 0.1 is the default since)
timeout 80 python3 tools/bench_scene.py scenes/dld_flow.toml scenes/dld_rbc.toml --device cuda:0 --steps 1200 --warmup 150 --skin 0.2 0.15 0.05 2>&1 | quiet | tail -8 | tee "$out/bench_skin.txt" | tee -a "$log"
timeout 40 python3 tools/profile_step.py scenes/dld_rbc.toml --device cuda:0 --warmup 30 --steps 20 2>&1 | quiet | tail -25 | tee "$out/profile_rbc.txt"
timeout 40 python3 tools/profile_step.py scenes/dld_flow.toml --device cuda:0 --warmup 30 --steps 20 2>&1 | quiet | tail -16 | tee "$out/profile_flow.txt"
timeout 40 python3 tools/probe_pair_passes.py scenes/dld_rbc.toml --device cuda:0 2>&1 | quiet | tail -15 | tee "$out/probe_pair_passes.txt" | tee -a "$log"
timeout 30 python3 tools/probe_pair_passes.py scenes/dld_flow.toml --device cuda:0 2>&1 | quiet | tail -12 | tee "$out/probe_pair_passes_flow.txt" | tee -a "$log"
timeout 120 python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 1 4 16 64 --seeds 2 --steps 200 --warmup 40 2>&1 | tee "$out/bench_batch.raw" | quiet | tail -9 | tee -a "$log"
WARPDLD_TEST_DEVICE=cuda:0 timeout 60 python3 -m pytest -q -p no:cacheprovider tests/test_graph_capture.py tests/test_replica_sums.py 2>&1 | tail -2 | tee -a "$log"
[ -f "$yardstick" ] && timeout 25 python3 "$yardstick" 1000000 list cuda:0 100 2>&1 | tail -3 | tee -a "$log"
timeout 40 python3 tools/bench_fluid.py --device cuda --n 1e6 --steps 200 --modes list+reorder+graph 2>&1 | tail -2 | tee -a "$log"
timeout 110 python3 -m warpdld validate cell-in-fluid --device cuda:0 --json 2>&1 | grep '^{' | tee -a "$out/validation.jsonl" | cut -c1-160 | tee -a "$log"
WARPDLD_TEST_DEVICE=cuda:0 timeout 110 python3 -m pytest -q -p no:cacheprovider tests/test_batch.py 2>&1 | tail -2 | tee -a "$log"
date -u | tee -a "$log"
