"""launch_rig --part/--split interface|loop (issue 25): which nodes each half starts (the recorder
renamed per half), which nodes of the domain are its own other half (not a second graph, when its
launcher names the same graph), a lock per half, the discovery range kept."""

from __future__ import annotations

import argparse
from pathlib import Path

from heli_bringup import split
from heli_bringup.launcher import NodeSpec, parse, ros_env, split_graph
from heli_bringup.process_guard import DomainLock
from heli_msgs_py import topics as T


def _graph() -> tuple[list[NodeSpec], NodeSpec]:
    nodes = [NodeSpec(n, "pkg", "exe", []) for n in (T.RECORDER_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE)]
    return nodes, NodeSpec(T.PLANT_NODE, "heli_model_sim", "plant_node", [])


def _halves(split_name: str) -> dict[str, tuple[list[str], str | None, dict[str, dict[str, str]]]]:
    out = {}
    for part in ("rig", "station"):
        nodes, plant = _graph()
        a = argparse.Namespace(part=part, split=split_name)
        got, src = split_graph(a, nodes, plant)
        out[part] = ([n.name for n in got], src.name if src else None, {n.name: n.params for n in got})
    return out


def test_split_interface_the_rig_runs_the_plant_alone_the_station_the_rest() -> None:
    h = _halves("interface")
    assert h["rig"][:2] == ([], T.PLANT_NODE)
    assert h["station"][:2] == ([T.RECORDER_STATION_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE], None)
    assert h["station"][2][T.RECORDER_STATION_NODE].get("reliability") is None  # the loop's only record: reliable


def test_split_loop_the_rig_runs_the_loop_and_its_recorder_the_station_a_recorder() -> None:
    h = _halves("loop")
    assert h["rig"][:2] == ([T.RECORDER_RIG_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE], T.PLANT_NODE)
    assert h["station"][:2] == ([T.RECORDER_STATION_NODE], None)
    assert h["station"][2][T.RECORDER_STATION_NODE]["reliability"] == "best_effort"  # the rig-link profile


def test_hardware_sources_and_the_live_view_go_where_they_belong() -> None:
    for sp in split.SPLITS:
        assert split.on_half("rig", sp, T.INTERFACE_NODE) and split.on_half("rig", sp, T.HIL_NODE)
        assert not split.on_half("station", sp, T.INTERFACE_NODE)
        assert split.on_half("station", sp, T.LIVE_VIEW_NODE) and not split.on_half("rig", sp, T.LIVE_VIEW_NODE)
    assert split.on_half("station", "interface", T.CONTROLLER_NODE) and split.on_half("rig", "loop", T.CONTROLLER_NODE)


def test_each_half_knows_the_other_halfs_names_and_their_union_is_the_graph() -> None:
    for sp in split.SPLITS:
        rig, station = split.half_nodes("rig", sp), split.half_nodes("station", sp)
        assert not rig & station  # no name on both halves: a node of my name is a second graph
        assert T.PLANT_NODE in rig and T.RECORDER_STATION_NODE in station
    assert split.launcher_node("rig") == "launch_rig_rig" and split.launcher_node("") == "launch_rig"


def test_the_graph_name_tells_the_own_half_from_a_foreign_one() -> None:
    mine = ("lab-a", "loop")
    assert split.same_graph(mine, {"graph": "lab-a", "split": "loop"}) is None
    assert "graph 'lab-b'" in split.same_graph(mine, {"graph": "lab-b", "split": "loop"})
    assert "--split interface" in split.same_graph(mine, {"graph": "lab-a", "split": "interface"})
    assert split.same_graph(mine, {}) == "a half that names no graph"
    assert split.default_graph_name(7, "loop") == split.default_graph_name(7, "loop") != split.default_graph_name(8, "loop")
    assert split.check_graph_name("lab-a.2") is None and "--graph" in split.check_graph_name("a b")


def test_graph_and_loop_options_parse() -> None:
    a = parse(["--part", "rig", "--split", "loop", "--graph", "lab-a", "--hardware"])
    assert (a.part, a.split, a.graph, a.hardware) == ("rig", "loop", "lab-a", True)


def test_the_halves_lock_apart_a_whole_run_and_a_second_half_do_not(tmp_path: Path) -> None:
    whole, rig, station = DomainLock(7, tmp_path), DomainLock(7, tmp_path, part="rig"), DomainLock(7, tmp_path, part="station")
    try:
        assert whole.acquire() == "" and rig.acquire() == "" and station.acquire() == ""
        assert "holds ROS_DOMAIN_ID=7" in DomainLock(7, tmp_path, part="rig").acquire()
        assert "holds ROS_DOMAIN_ID=7" in DomainLock(7, tmp_path).acquire()
    finally:
        for lk in (whole, rig, station):
            lk.release()


def test_a_half_keeps_the_callers_discovery_range_a_whole_run_does_not(monkeypatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert ros_env(5, keep_range=True)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert ros_env(5)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_the_launch_file_starts_one_half(monkeypatch) -> None:
    import importlib.util

    launch_file = Path(__file__).resolve().parents[1] / "launch" / "rig.launch.py"
    spec = importlib.util.spec_from_file_location("heli_bringup_rig_launch_split", launch_file)
    rig = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rig)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert [d["name"] for d in rig.node_descriptions({"out": "/tmp/heli-split-rig", "part": "rig"})] == [T.PLANT_NODE]
    station = rig.node_descriptions({"out": "/tmp/heli-split-station", "part": "station"})
    assert T.PLANT_NODE not in [d["name"] for d in station] and T.CONTROLLER_NODE in [d["name"] for d in station]
    assert {d["additional_env"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] for d in station} == {"SUBNET"}
