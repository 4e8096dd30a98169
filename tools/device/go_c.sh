# warm: validation rows at the current time step (issue 15 item 1, 16 item 7), time-boxed, ~390 s
source tools/device/env.sh
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
validate validation.jsonl 30 temperature
# eight seeds at 1.27 came in session 24 (1.027 ± 0.004); the seed-to-seed scatter of η (±1.4 %) is
# above one run's error bar, so η is read as a mean over seeds
# the calibration 1.29 that would centre η moved the quick spin case by +5 % (docs/fluid.md): the
# full-size spin and eight viscosity seeds at 1.29 decide it
validate_at() { local file=$1 t=$2; shift 2; timeout -s KILL $t python3 tools/run_validation.py --device cuda:0 --viscosity-calibration 1.29 --out $OUT/$file "$@" 2>&1 | quiet | tail -4; }
validate_at validation_cal129.jsonl 110 spin viscosity viscosity:seed=22 viscosity:seed=23 viscosity:seed=24 viscosity:seed=25 \
  viscosity:seed=26 viscosity:seed=27 viscosity:seed=28
validate validation.jsonl 30 spin  # at 1.27, beside
validate validation.jsonl 100 stream-width:row_shift=2.4
validate validation.jsonl 110 cell-in-fluid
date -u
