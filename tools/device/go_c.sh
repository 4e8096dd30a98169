# warm: validation rows at the current time step (issue 15 item 1, 16 item 7), time-boxed, ~540 s
source tools/device/env.sh
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
validate validation.jsonl 60 temperature
# eight seeds: at full size the seed-to-seed scatter of η (±2 %, session 23) is above one run's error bar
validate validation.jsonl 150 viscosity viscosity:seed=22 viscosity:seed=23 viscosity:seed=24 viscosity:seed=25 \
  viscosity:seed=26 viscosity:seed=27 viscosity:seed=28
validate validation.jsonl 120 stream-width:row_shift=2.4
validate validation.jsonl 90 cell-in-fluid
validate validation.jsonl 90 shear-tumbling
validate validation.jsonl 90 shear-tank-treading
date -u
