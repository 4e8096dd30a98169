# call 1 (cold), carry [".gpu/a", ".gpu/c"]: the first half of Warp, and Warp's CPU compiler library
# (the bundle leaves it out; without it every CPU kernel of a GPU build fails to load)
mkdir -p .gpu-site/warp/bin && cp .gpu/a/warp.part0 .gpu-site/ \
  && xz -dc .gpu/c/warp-clang.so.xz > .gpu-site/warp/bin/warp-clang.so \
  && nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
