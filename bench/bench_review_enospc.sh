#!/usr/bin/env bash
# The review on a real full file system (ENOSPC), as root: a 128 KiB tmpfs mounted under /tmp as
# the report folder; unmounted at the end (trap).
#   sudo bash bench/bench_review_enospc.sh BAG
# Expect: every check and the verdict printed, one "[review] NOT WRITTEN  FILE: disk full (ENOSPC:
# No space left on device)" line per output that did not fit, exit 1, no traceback; what fits is
# written (a failed file's partial blocks are freed for the next one). The tests use /dev/full
# symlinks instead (tests/faults/test_faults_review_honest.py; no root).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BAG="$(realpath "${1:?usage: bench_review_enospc.sh BAG}")"
cd "$ROOT"
# shellcheck disable=SC1091
source scripts/env.sh
D="$(mktemp -d /tmp/heli_review_enospc.XXXXXX)"
mount -t tmpfs -o size=128k tmpfs "$D"
trap 'umount "$D" && rmdir "$D"' EXIT
set +e
install/heli_bringup/lib/heli_bringup/review "$BAG" --out "$D/report" --no-progress
echo "review exit code: $?"
set -e
ls -l "$D/report"
df -h "$D" | tail -1
