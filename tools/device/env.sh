# sourced by every GPU call
test -d .gpu-site/warp || { echo "no .gpu-site/warp"; exit 3; }
export PYTHONPATH=$PWD/.gpu-site:$PWD WARP_CACHE_PATH=$PWD/.gpu-cache PYTHONUNBUFFERED=1 WARPDLD_CACHE=$PWD/.gpu-wdcache
mkdir -p $WARP_CACHE_PATH
# drop Warp's module-load lines
quiet() { grep -v -e "^Module" -e "^Warp"; }
# validate JSONL SECONDS CASE[:opts]...: validation cases on the card, killed at SECONDS, rows appended to $OUT/JSONL
validate() { local file=$1 t=$2; shift 2; timeout -s KILL $t python3 tools/run_validation.py --device cuda:0 --out $OUT/$file "$@" 2>&1 | quiet | tail -4; }
