# warm: validation rows at the current time step (issue 15 item 1, 16 item 7), time-boxed, ~540 s
source tools/device/env.sh
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
validate validation.jsonl 60 temperature
validate validation.jsonl 90 viscosity
validate validation.jsonl 120 stream-width:row_shift=2.4
validate validation.jsonl 90 cell-in-fluid
validate validation.jsonl 90 shear-tumbling
validate validation.jsonl 90 shear-tank-treading
date -u
