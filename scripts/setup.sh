#!/usr/bin/env bash
# Idempotent set-up used by both README commands:
#   1. create .venv (Python 3.11+) if missing
#   2. install requirements.txt when it changed since the last install (else no network)
#   3. colcon build --symlink-install when the package layout changed: the packages under src/
#      and tests/ (heli_system_tests: the node and graph tests), per-package arguments from
#      colcon.meta
# Then `source scripts/env.sh` gives the workspace environment.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PY="${PYTHON:-python3}"

if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version 2>&1)"
  "$PY" -m venv .venv
fi

req_hash="$(sha256sum requirements.txt | cut -d' ' -f1)"
if [ "$(cat .venv/.requirements.sha256 2>/dev/null || true)" != "$req_hash" ]; then
  echo "[setup] installing requirements.txt into .venv"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
  echo "$req_hash" > .venv/.requirements.sha256
else
  echo "[setup] requirements up to date"
fi

# Node.js test client of the live view (tests/live, pinned by its package-lock.json):
# `npm ci` when the lockfile changed since the last install (like the requirements hash)
lock=tests/live/package-lock.json
if [ -f "$lock" ]; then
  npm_hash="$(sha256sum "$lock" | cut -d' ' -f1)"
  if [ "$(cat tests/live/node_modules/.lock.sha256 2>/dev/null || true)" != "$npm_hash" ]; then
    echo "[setup] npm ci in tests/live"
    (cd tests/live && npm ci --no-audit --no-fund --loglevel=error)
    echo "$npm_hash" > tests/live/node_modules/.lock.sha256
  fi
fi

# Rebuild when the set of files under src/, any package manifest or colcon.meta changed
# (python sources are symlinked, so edits need no rebuild; heli_system_tests installs only its
# manifest, so test files added under tests/ need none either).
layout_hash="$( (find src tests/resource -type f ! -path '*/__pycache__/*' ! -name '*.pyc' | LC_ALL=C sort; \
  cat src/*/setup.py src/*/setup.cfg src/*/package.xml tests/setup.py tests/setup.cfg tests/package.xml colcon.meta) \
  | sha256sum | cut -d' ' -f1)"
if [ ! -f install/setup.bash ] || [ "$(cat install/.layout.sha256 2>/dev/null || true)" != "$layout_hash" ]; then
  echo "[setup] colcon build"
  # shellcheck disable=SC1091
  source .venv/bin/activate
  colcon --log-base build/log build --symlink-install --base-paths src tests --metas ./colcon.meta \
    --event-handlers console_direct- summary+ >/dev/null
  echo "$layout_hash" > install/.layout.sha256
else
  echo "[setup] workspace build up to date"
fi
