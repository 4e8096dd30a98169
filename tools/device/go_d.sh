# warm: the cell at rest 1e5 steps, the shear sweep with its plot (issue 16 item 7)
source tools/device/env.sh
validate validation2.jsonl 240 cell-at-rest:steps=100000
timeout -s KILL 280 python3 -m warpdld validate shear-sweep --device cuda:0 --json --png $OUT/shear_sweep.png 2>&1 | quiet | tee $OUT/shear_sweep.txt | tail -8
date -u
