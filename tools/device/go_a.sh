# call 2 (cold): unpack, then the benchmark rows of tools/run_gpu_rows.sh, cut at ${1:-545} s in all
t0=$(date +%s)
source tools/device/setup.sh
source tools/device/env.sh
echo "setup $(( $(date +%s) - t0 )) s"
timeout -s KILL $(( ${1:-545} - ($(date +%s) - t0) )) bash tools/run_gpu_rows.sh $OUT/rows .gpu-old .gpu-extra/yardstick_sdpd.py
cd $OUT && tar -czf rows.tgz rows && rm -rf rows
