# warm: validation rows at the current time step (issue 15 item 1, 16 item 7), time-boxed, ~540 s
source tools/device/env.sh
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
validate validation.jsonl 30 temperature
# eight seeds: at full size the seed-to-seed scatter of η (±2 %, session 23) is above one run's error bar
validate validation.jsonl 120 viscosity viscosity:seed=22 viscosity:seed=23 viscosity:seed=24 viscosity:seed=25 \
  viscosity:seed=26 viscosity:seed=27 viscosity:seed=28
validate validation.jsonl 100 stream-width:row_shift=2.4
validate validation.jsonl 110 cell-in-fluid
# 43 strain units at 200/s, 0.215 s of flow: no row came inside 80 s in session 23
validate validation.jsonl 180 shear-tumbling
date -u
