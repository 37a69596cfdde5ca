"""`param apply NODE FILE [--dry-run]` (heli_bringup.gains_apply, issue 24's live path) on a
running pid_node through its real parameter services: a dry run prints the differences and
changes nothing; the real one changes them all at once and reads them back; a file with one bad
value changes nothing (atomic); unknown names are refused before anything is sent."""

from __future__ import annotations

import subprocess

from harness import executable, ros_env, wait_for


def _apply(procs, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(executable("heli_bringup", "param")), "apply", "/heli/pid", *args], env=ros_env(procs.domain_id),
                          capture_output=True, text=True, timeout=60)


def _gains(tmp_path, name: str, body: str):
    p = tmp_path / name
    p.write_text("/heli/pid:\n  ros__parameters:\n" + body)
    return p


def test_apply_gains_dry_run_then_for_real(procs, probe, tmp_path):
    procs.node("heli_controller", "pid_node", "-r", "__ns:=/heli")
    wait_for(lambda: "/heli/pid" in [f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()], 20, "pid_node up")
    names = ["pitch.p", "pitch.i", "yaw.d", "roll.p"]
    before = probe.get_parameters("/heli/pid", names)
    assert before == {"pitch.p": 30.0, "pitch.i": 0.01, "yaw.d": 50.0, "roll.p": 50.0}  # table 4.6 (pid.yaml defaults)
    gains = _gains(tmp_path, "gains.yaml", "    pitch:\n      p: 35.0\n      i: 20\n    yaw:\n      d: 12.0\n    roll:\n      p: 50.0\n")

    dry = _apply(procs, str(gains), "--dry-run")
    assert dry.returncode == 0, dry.stderr
    assert "3 of 4 parameters" in dry.stdout and "dry run: nothing changed" in dry.stdout, dry.stdout
    assert "  pitch.p: 30.0 -> 35.0" in dry.stdout and "  pitch.i: 0.01 -> 20" in dry.stdout and "  yaw.d: 50.0 -> 12.0" in dry.stdout
    assert "roll.p" not in dry.stdout  # equal: not a difference
    assert probe.get_parameters("/heli/pid", names) == before

    real = _apply(procs, str(gains))
    assert real.returncode == 0, real.stderr
    assert "applied 3 parameters to /heli/pid, read back equal (1 already equal)" in real.stdout, real.stdout
    assert probe.get_parameters("/heli/pid", names) == {"pitch.p": 35.0, "pitch.i": 20.0, "yaw.d": 12.0, "roll.p": 50.0}

    again = _apply(procs, str(gains))
    assert again.returncode == 0 and "0 of 4 parameters" in again.stdout, again.stdout

    # one value the node refuses: nothing of the file changes (one atomic request)
    bad = _gains(tmp_path, "bad.yaml", "    pitch.p: 40.0\n    yaw.d: -1.0\n")
    r = _apply(procs, str(bad))
    assert r.returncode == 1 and "refused by /heli/pid" in r.stderr and "yaw.d" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert probe.get_parameters("/heli/pid", ["pitch.p", "yaw.d"]) == {"pitch.p": 35.0, "yaw.d": 12.0}

    # a name the node does not declare: exit 2, nothing sent
    unknown = _gains(tmp_path, "unknown.yaml", "    pitch.p: 41.0\n    pitch.pp: 1.0\n")
    r = _apply(procs, str(unknown))
    assert r.returncode == 2 and "has no parameter pitch.pp" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert probe.get_parameters("/heli/pid", ["pitch.p"]) == {"pitch.p": 35.0}

    # a read-only parameter that differs (the controller type is fixed at start): refused, exit 1
    ro = _gains(tmp_path, "ro.yaml", "    controller.type: lqr\n    pitch.p: 41.0\n")
    r = _apply(procs, str(ro), "--dry-run")
    assert r.returncode == 1 and "controller.type of /heli/pid is read-only" in r.stderr, r.stderr
    assert "  controller.type: 'pid' -> 'lqr'" in r.stdout, r.stdout

    # an unreadable file: one line, exit 2
    r = _apply(procs, str(tmp_path / "none.yaml"))
    assert r.returncode == 2 and "none.yaml" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
