#!/usr/bin/env bash
# README test command: all set-up, then lint and the whole test suite.
#   bash scripts/test.sh --fast [pytest args]   the unit tier only: -m "not node and not slow", no
#                                               processes (docs/CONTRIBUTING.md "Test tiers")
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
ruff check .
export HELI_TEST_DOMAIN_ID="$ROS_DOMAIN_ID"
set +e
tier=()
if [ "${1:-}" = "--fast" ]; then
  shift
  tier=(-m "not node and not slow")
  echo "[test] unit tier: -m 'not node and not slow'"
fi
python -m pytest "${tier[@]}" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "[test] pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"
