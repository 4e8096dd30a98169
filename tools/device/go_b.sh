# warm: the DP/ZZ pair as a batch of 2 (resumes when run again), SIGTERM at ${1:-480} s
source tools/device/env.sh
t0=$(date +%s)
timeout -s TERM ${1:-480} python3 -m warpdld sweep run tools/device/dpzz.toml --workspace runs/dpzz --device cuda:0 --batch 2 2>&1 | quiet | tail -40
sleep 20
python3 -m warpdld sweep status runs/dpzz | tee $OUT/dpzz_status.txt
# where each cell is (centroid, mean u along x): a cell that lags or is held shows before its verdict
for f in runs/dpzz/points/*/out/log.jsonl; do echo "$f: $(tail -n 1 $f)"; done | tee -a $OUT/dpzz_status.txt
python3 -m warpdld sweep collect runs/dpzz && cp runs/dpzz/sweep.csv $OUT/ 2>/dev/null
echo "wall $(( $(date +%s) - t0 )) s"
tar -czf $OUT/dpzz.tgz --exclude='*.h5' --exclude='*.ckpt*' --exclude=flow_cache runs/dpzz
