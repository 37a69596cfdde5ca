#!/usr/bin/env bash
# Idempotent set-up used by both README commands:
#   1. create .venv (Python 3.11+) if missing
#   2. install requirements.txt when it changed since the last install (else no network)
#   3. the example plug-ins of tests/plugins (setup.py develop into .venv) when they changed
#   4. colcon build --symlink-install when the package layout changed: the packages under src/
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

# Example plug-ins (tests/plugins/*: distributions outside the workspace that add role
# implementations by entry points only, docs/ARCHITECTURE.md): editable installs into .venv (setup.py develop), as a
# user installs a third-party plug-in; redone when a file or the setup.py of one changed
for plug in tests/plugins/*/setup.py; do
  [ -f "$plug" ] || continue
  d="$(dirname "$plug")"
  plug_hash="$( (find "$d" -type f ! -path '*/__pycache__/*' ! -name '*.pyc' ! -path '*.egg-info/*' | LC_ALL=C sort; cat "$plug") \
    | sha256sum | cut -d' ' -f1)"
  stamp=".venv/.plugin.$(basename "$d").sha256"
  if [ "$(cat "$stamp" 2>/dev/null || true)" != "$plug_hash" ]; then
    echo "[setup] setup.py develop $d (entry points into .venv)"
    (cd "$d" && "$ROOT/.venv/bin/python" -W ignore setup.py -q develop --no-deps >/dev/null)  # (no wheel package: pip -e cannot)
    echo "$plug_hash" > "$stamp"
  fi
done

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

# Firmware (firmware/, issue 22): the AVR toolchain and simavr from apt when missing (apt-get
# update once, only then), then `make -C firmware` (release .elf/.hex + the simavr harness shim)
# and `make -C firmware debug` (the WDT test build). Both makes are no-ops when up to date.
fw_missing=()
command -v avr-gcc >/dev/null 2>&1 || fw_missing+=(gcc-avr)
[ -f /usr/lib/avr/include/avr/io.h ] || fw_missing+=(avr-libc)
command -v simavr >/dev/null 2>&1 || fw_missing+=(simavr)
[ -f /usr/include/simavr/sim_avr.h ] || fw_missing+=(libsimavr-dev)
command -v make >/dev/null 2>&1 || fw_missing+=(make)
command -v cc >/dev/null 2>&1 || fw_missing+=(gcc libc6-dev)
# Two-host tests (tests/twohost.py, issue 25): libfaketime offsets the rig side's wall clock
# (Debian `faketime`, its preload library from `libfaketime`), tcpdump captures the host's own
# interfaces (no packet of the namespaces may reach them); installed in the same apt-get call
command -v faketime >/dev/null 2>&1 || fw_missing+=(faketime)
[ -n "$(find /usr/lib -name libfaketime.so.1 -print -quit 2>/dev/null)" ] || fw_missing+=(libfaketime)
command -v tcpdump >/dev/null 2>&1 || fw_missing+=(tcpdump)
if [ "${#fw_missing[@]}" -gt 0 ]; then
  apt_cmd=()
  if [ "$(id -u)" -eq 0 ]; then
    apt_cmd=(env DEBIAN_FRONTEND=noninteractive)
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    apt_cmd=(sudo env DEBIAN_FRONTEND=noninteractive)
  fi
  if [ "${#apt_cmd[@]}" -eq 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "[setup] firmware toolchain / two-host test tools missing: ${fw_missing[*]}; apt-get cannot run here (needs root or sudo)." >&2
    echo "[setup] install it with: sudo apt-get update && sudo apt-get install -y ${fw_missing[*]}" >&2
    exit 1
  fi
  echo "[setup] apt-get install ${fw_missing[*]}"
  "${apt_cmd[@]}" apt-get update -qq
  "${apt_cmd[@]}" apt-get install -y -qq --no-install-recommends "${fw_missing[@]}" >/dev/null
fi
if make -q -C firmware all debug >/dev/null 2>&1; then
  echo "[setup] firmware build up to date"
else
  echo "[setup] make -C firmware (all + debug)"
  make -s -C firmware all debug
fi
