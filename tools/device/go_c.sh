# warm: validation rows at the current time step (issue 15 item 1, 16 item 7), time-boxed, ~540 s
source tools/device/env.sh
v() { local t=$1; shift; timeout -s KILL $t python3 tools/run_validation.py --device cuda:0 --out $OUT/validation.jsonl "$@" 2>&1 | grep -v -e "^Module" -e "^Warp" | tail -4; }
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
v 60 temperature
v 90 viscosity
v 120 stream-width:row_shift=2.4
v 90 cell-in-fluid
v 90 shear-tumbling
v 90 shear-tank-treading
date -u
