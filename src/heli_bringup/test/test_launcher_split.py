"""launch_rig --part/--split interface (issue 25): which nodes each half starts, which nodes of the
domain are its own other half (not a second graph), a lock per half, the discovery range kept."""

from __future__ import annotations

from pathlib import Path

from heli_bringup.launcher import NodeSpec, other_half, part_nodes, ros_env
from heli_bringup.process_guard import DomainLock
from heli_msgs_py import topics as T


def _graph() -> tuple[list[NodeSpec], NodeSpec]:
    nodes = [NodeSpec(n, "pkg", "exe", []) for n in (T.RECORDER_NODE, T.ESTIMATOR_NODE, T.CONTROLLER_NODE)]
    return nodes, NodeSpec(T.PLANT_NODE, "heli_model_sim", "plant_node", [])


def test_the_rig_half_starts_the_plant_alone_the_station_the_rest() -> None:
    nodes, plant = _graph()
    assert part_nodes("rig", nodes, plant) == ([], plant)
    assert part_nodes("station", nodes, plant) == (nodes, None)


def test_each_half_ignores_the_other_halfs_nodes_only() -> None:
    assert other_half("station") == {T.PLANT_NODE}
    rig_ignores = other_half("rig")
    assert T.PLANT_NODE not in rig_ignores  # a second plant is a second graph
    assert {T.CONTROLLER_NODE, T.ESTIMATOR_NODE, T.RECORDER_NODE} <= rig_ignores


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
