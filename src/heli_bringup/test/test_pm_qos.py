"""heli_bringup.pm_qos: the request is written as the kernel reads it and withdrawn on close;
the launcher goes on without it when the device refuses."""

from __future__ import annotations

import struct

import pytest

from heli_bringup.launcher import cpu_latency_request
from heli_bringup.pm_qos import CpuLatencyRequest


def test_request_written_held_and_withdrawn(tmp_path) -> None:
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    with CpuLatencyRequest(20, device=dev) as req:
        assert req.held
        assert struct.unpack("<i", dev.read_bytes()) == (20,)  # s32 microseconds, as the kernel parses it
    assert not req.held


def test_bad_value_and_refused_device(tmp_path, capsys) -> None:
    with pytest.raises(ValueError, match=">= 0"):
        CpuLatencyRequest(-5)
    with pytest.raises(OSError):
        CpuLatencyRequest(0, device=tmp_path / "missing_dir" / "cpu_dma_latency").open()
    assert cpu_latency_request(-1) is None  # not asked for: nothing touched
    assert capsys.readouterr().out == ""
    assert cpu_latency_request(0, device=tmp_path / "missing_dir" / "cpu_dma_latency") is None
    assert "not held" in capsys.readouterr().out  # refused: the run goes on and says why
    ok = tmp_path / "dev"
    ok.write_bytes(b"")
    req = cpu_latency_request(0, device=ok)
    assert req is not None and req.held and "holding" in capsys.readouterr().out
    req.close()
