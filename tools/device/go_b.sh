# warm: the DP/ZZ pair as a batch of 2 (resumes when run again, a failed pair too: session 26's list
# overflow, which the list's headroom now prevents), SIGTERM at ${1:-480} s
source tools/device/env.sh
t0=$(date +%s)
# a later session goes on from the state an earlier one brought back (the machine's disk goes back
# with it): the parts copied into .gpu-runs/ here, carried in a warm call before this one
if [ ! -d runs/dpzz ] && ls .gpu-runs/dpzz_state.txz.* > /dev/null 2>&1; then
  cat .gpu-runs/dpzz_state.txz.* | xz -d | tar -x && echo "restored runs/dpzz from .gpu-runs"
fi
timeout -s TERM ${1:-480} python3 -m warpdld sweep run tools/device/dpzz.toml --workspace runs/dpzz --device cuda:0 --batch 2 --retry-failed 2>&1 | quiet | tail -40
sleep 20
python3 -m warpdld sweep status runs/dpzz | tee $OUT/dpzz_status.txt
# where each cell is (centroid, mean u along x): a cell that lags or is held shows before its verdict
for f in runs/dpzz/points/*/out/log.jsonl; do echo "$f: $(tail -n 1 $f)"; done | tee -a $OUT/dpzz_status.txt
python3 -m warpdld sweep collect runs/dpzz && cp runs/dpzz/sweep.csv $OUT/ 2>/dev/null
echo "wall $(( $(date +%s) - t0 )) s"
tar -czf $OUT/dpzz.tgz --exclude='*.h5' --exclude='*.ckpt*' --exclude=flow_cache runs/dpzz
# the whole workspace (checkpoints, flows, out.h5) in parts of at most 15 MiB (files back: 16 MiB
# each, 8 in all), to copy into .gpu-runs/ here for the next session
tar -cf - runs/dpzz | xz -T0 -3 | split -b 15M -d -a 1 - $OUT/dpzz_state.txz.
ls -la $OUT
