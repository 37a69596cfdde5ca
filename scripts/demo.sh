#!/usr/bin/env bash
# README's main command: all set-up, then the 60 s fig. 4.13 closed-loop scenario in
# lockstep simulation (plant, CEKF, PIDs, recorder as separate processes), recorded to a
# rosbag2 MCAP bag and reviewed; prints where the report is; exits 1 if a review check fails.
#   bash scripts/demo.sh [launch_rig options, e.g. --out runs/demo --duration 60]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
echo "[demo] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
exec "$ROOT/install/heli_bringup/lib/heli_bringup/launch_rig" --duration 60 --profile fig_4_13 --check "$@"
