# warm: the cell at rest 1e5 steps, the shear sweep with its plot (issue 16 item 7)
source tools/device/env.sh
v() { local t=$1; shift; timeout -s KILL $t python3 tools/run_validation.py --device cuda:0 --out $OUT/validation2.jsonl "$@" 2>&1 | grep -v -e "^Module" -e "^Warp" | tail -4; }
v 240 cell-at-rest:steps=100000
timeout -s KILL 280 python3 -m warpdld validate shear-sweep --device cuda:0 --json --png $OUT/shear_sweep.png 2>&1 | grep -v -e "^Module" -e "^Warp" | tee $OUT/shear_sweep.txt | tail -8
date -u
