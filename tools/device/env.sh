# sourced by every GPU call
test -d .gpu-site/warp || { echo "no .gpu-site/warp"; exit 3; }
export PYTHONPATH=$PWD/.gpu-site:$PWD WARP_CACHE_PATH=$PWD/.gpu-cache PYTHONUNBUFFERED=1 WARPDLD_CACHE=$PWD/.gpu-wdcache
mkdir -p $WARP_CACHE_PATH
