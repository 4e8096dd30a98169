# first call after the copy of part0: unpack Warp and trimesh (sourced)
cat .gpu-site/warp.part0 .gpu/b/warp.part1 | xz -d | tar -x -C .gpu-site && rm .gpu-site/warp.part0
python3 -m pip install -q --no-deps --no-index --target .gpu-site .gpu/b/trimesh-*.whl
