# warm: the cell in shear (issue 16 item 7), ~560 s; the trajectories are for tools/plot_shear.py (θ, θ_D
# against strain at the two Ca)
source tools/device/env.sh
# 43 strain units at 200/s, 0.215 s of flow (3.1e5 steps at ~1 870 steps/s): no row inside 80 s
# (session 23), 150 s (24), 190 s (25); 3/3 in 217 s (26, 1 501 steps/s)
validate validation2.jsonl 270 shear-tumbling:trajectory=$OUT/tumbling.npz
# tank-treading at Fischer's 70/s over 10 strain units after 2 (session 25: 8 + 2 in 48 s, TT, f/γ̇
# +26 % on Fischer, area 1.1 %); the shear sweep's rates go one per call (`--shear-rates`)
validate validation2.jsonl 280 shear-tank-treading:strain=10,transient=2,trajectory=$OUT/tank_treading.npz
date -u
