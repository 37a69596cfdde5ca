"""The `param` executable (our `ros2 param`) tunes a running pid_node through its real
parameter services; a rejected value prints the node's reason and changes nothing."""

from __future__ import annotations

import subprocess

from harness import executable, ros_env, wait_for


def _param(procs, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(executable("heli_bringup", "param")), *args], env=ros_env(procs.domain_id),
                          capture_output=True, text=True, timeout=60)


def test_param_set_get_list_and_rejection(procs, probe):
    procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli")
    wait_for(lambda: "/heli/pid" in [f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()], 20, "pid_node up")
    ok = _param(procs, "set", "/heli/pid", "roll.p", "40.0")
    assert ok.returncode == 0, ok.stderr
    assert "set roll.p = 40.0" in ok.stdout
    got = _param(procs, "get", "/heli/pid", "roll.p", "pitch.i")
    assert got.returncode == 0 and "roll.p: 40.0" in got.stdout and "pitch.i: 0.01" in got.stdout, got.stdout
    bad = _param(procs, "set", "/heli/pid", "roll.p", "-1.0")
    assert bad.returncode == 1 and "rejected" in bad.stderr and "roll.p" in bad.stderr, bad.stderr
    assert probe.get_parameters("/heli/pid", ["roll.p"])["roll.p"] == 40.0
    names = _param(procs, "list", "/heli/pid")
    assert names.returncode == 0 and "roll.antiwindup_strategy" in names.stdout.split()


def test_param_unknown_names_and_typed_echo(procs, probe, tmp_path):
    """An unknown name is one line naming it (no traceback), exit 1; set echoes the value the
    node stored (a '1e-06' string taken as the number)."""
    procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli")
    wait_for(lambda: "/heli/pid" in [f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()], 20, "pid_node up")
    for verb in (["get", "/heli/pid", "roll.p", "nope"], ["describe", "/heli/pid", "nope"], ["set", "/heli/pid", "nope", "1.0"]):
        r = _param(procs, *verb)
        assert r.returncode == 1 and "has no parameter nope" in r.stderr and "Traceback" not in r.stderr, (verb, r.stderr)
    tiny = _param(procs, "set", "/heli/pid", "roll.d", "1e-06")
    assert tiny.returncode == 0 and "set roll.d = 1e-06" in tiny.stdout, tiny.stdout
    arr = _param(procs, "get", "/heli/pid", "lqr.r")
    assert arr.returncode == 0 and "array(" not in arr.stdout and "lqr.r: [" in arr.stdout, arr.stdout
    f = tmp_path / "p.yaml"
    f.write_text("/heli/pid:\n  ros__parameters:\n    roll.p: 42.0\n    nope: 1.0\n")
    ld = _param(procs, "load", "/heli/pid", str(f))
    assert ld.returncode == 1 and "rejected nope" in ld.stderr and "Traceback" not in ld.stderr, ld.stderr
    assert probe.get_parameters("/heli/pid", ["roll.p"])["roll.p"] == 42.0  # the known one still loaded
    assert "1 of them different from the node's values" in ld.stdout, ld.stdout
    dump = tmp_path / "dump.yaml"
    dump.write_text(_param(procs, "dump", "/heli/pid").stdout)
    back = _param(procs, "load", "/heli/pid", str(dump))
    assert back.returncode == 0 and "0 of them different" in back.stdout, back.stdout + back.stderr
