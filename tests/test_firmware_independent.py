"""Independent check of the firmware: tests/firmware_check/independent_check.c drives the
release .elf in simavr through its own minimal libsimavr calls (not the project's shim nor
heli_model_sim.avr_board), using only the documented protocol and pin map (firmware/README.md):
#ARM, command lines every 20 ms, then silence or garbage, then commands again without #ARM.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.node  # compiles and runs a C checker

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "tests" / "firmware_check" / "independent_check.c"
ELF = ROOT / "firmware" / "build" / "heli_rig.elf"


@pytest.fixture(scope="module")
def checker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler (cc): scripts/setup.sh installs gcc"
    assert Path("/usr/include/simavr/sim_avr.h").is_file(), "libsimavr-dev missing: run `bash scripts/setup.sh`"
    assert ELF.is_file(), f"{ELF} not built: run `bash scripts/setup.sh` (make -C firmware)"
    exe = tmp_path_factory.mktemp("fwcheck") / "independent_check"
    subprocess.run([cc, "-O2", "-I/usr/include/simavr", "-o", str(exe), str(SRC), "-lsimavr"], check=True)
    return exe


@pytest.mark.parametrize("mode", ["silence", "garbage"])
def test_outside_driver_sees_safe_within_120ms_and_latched(checker: Path, mode: str) -> None:
    out = subprocess.run([str(checker), str(ELF), mode], capture_output=True, text=True, timeout=120, check=True).stdout
    kv = dict(line.split("=", 1) for line in out.splitlines() if "=" in line and not line.startswith("Loaded"))
    armed = [float(x) for x in kv["armed_us"].split(",")]
    assert 1000.0 < armed[0] <= 1250.0 + 1.0  # ESC on its way to 25 % (1250 us) under the slew guard
    for got, want in zip(armed[1:], [1400.0, 1600.0, 1700.0, 1800.0], strict=True):
        assert abs(got - want) <= 1.0, (armed, out)
    latency_ms = (float(kv["safe_fall_us"]) - float(kv["last_cmd_us"])) / 1000.0
    assert latency_ms <= 120.0, out
    assert kv["latched_after_return"].startswith("1"), out
