# warm: the paper's cell, 3e5 steps after its flow-only pre-run (issue 15 item 4, issue 14's start
# printout), SIGTERM at ${1:-500} s (checkpoint, resumable)
source tools/device/env.sh
t0=$(date +%s)
nvidia-smi --query-gpu=name --format=csv,noheader; git log --oneline -1
if [ -f runs/long/checkpoint.ckpt ]; then r=--resume; else r=; fi
timeout -s TERM ${1:-500} python3 -m warpdld run scenes/dld_rbc.toml --out runs/long $r --flow-cache runs/flows \
  -o run.steps=300000 -o output.usd=false -o output.interval=10000 -o run.verdict=false 2>&1 \
  | quiet | tee -a $OUT/long.txt | tail -30
sleep 5
cp runs/long/log.jsonl $OUT/long_log.jsonl
echo "wall $(( $(date +%s) - t0 )) s"
