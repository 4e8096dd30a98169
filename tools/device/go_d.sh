# warm: the cell at rest 1e5 steps, the tank-treading case (issue 16 item 7)
source tools/device/env.sh
validate validation2.jsonl 240 cell-at-rest:steps=100000
# tank-treading at Fischer's 57.1/s over 10 strain units after 2 (0.21 s of flow; the default 26 + 4
# would take 0.53 s); the shear sweep's rates go one per call (`--shear-rates`): each takes minutes
validate validation2.jsonl 280 shear-tank-treading:strain=10,transient=2
date -u
