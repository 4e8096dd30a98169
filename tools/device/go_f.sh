# warm: the batch table's extra rows (issue 17 item 2): mixed C, and 8 of 16 frozen, ~200 s
source tools/device/env.sh
timeout 100 python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 16 --viscosity-ratios 1 5 --seeds 2 --steps 200 --warmup 40 2>&1 | quiet | grep -v "^   " | tail -5 | tee $OUT/batch_mixed_c.txt
timeout 100 python3 tools/bench_batch.py scenes/dld_rbc.toml --device cuda:0 --replicas 1 16 --frozen 8 --seeds 2 --steps 200 --warmup 40 2>&1 | quiet | grep -v "^   " | tail -5 | tee $OUT/batch_frozen.txt
