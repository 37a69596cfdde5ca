#!/usr/bin/env bash
# A real full disk (ENOSPC) under the recorder, as root: an 8 MiB tmpfs mounted under /tmp,
# the recorder writing to it, a source of ~3.5 MB/s; unmounted at the end (trap).
#   sudo bash bench/bench_recorder_enospc.sh
# Expect: recorder exit 3, one "[ERROR] ... disk full (ENOSPC ...): recording stopped" line, the bag
# cut at its last flush and closed in place (its .space_reserve freed for the summary), make_reader
# reading exactly the flushed messages. The test suite uses RLIMIT_FSIZE instead (no root).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source scripts/env.sh
D="$(mktemp -d /tmp/heli_enospc.XXXXXX)"
mount -t tmpfs -o size=8m tmpfs "$D"
R="" S=""
cleanup() {
  [ -n "$S" ] && kill -INT "$S" 2>/dev/null || true
  [ -n "$R" ] && kill -INT "$R" 2>/dev/null || true
  wait 2>/dev/null || true
  umount "$D" && rmdir "$D"
}
trap cleanup EXIT
LOG="$(mktemp /tmp/heli_enospc_rec.XXXXXX.log)"
install/heli_bringup/lib/heli_bringup/recorder --ros-args -p output:="$D/bag" -p flush_period:=0.2 >"$LOG" 2>&1 &
R=$!
sleep 3
python tests/procs/stream_pub.py --name big --n 1000 --rate 100 --topics pid_state --positions 2000 >/dev/null 2>&1 &
S=$!
set +e
wait "$R"
echo "recorder exit code: $?"
set -e
R=""
cat "$LOG"
python - "$D/bag" <<'PY'
import sys
from mcap.reader import make_reader
from heli_bringup import bagio, recorder_health as H
bag = sys.argv[1]
h = H.read(bag)
print("health record: write_error =", h["write_error"], "| flushed =", sum(h["flushed"].values()))
bagio.finish_after_recorder(bag)
with open(bagio.mcap_files(bag)[0], "rb") as f:
    print("make_reader messages:", sum(1 for _ in make_reader(f).iter_messages()))
PY
