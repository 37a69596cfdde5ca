"""The Foxglove layout shipped for live_view (share/heli_bringup/foxglove/heli_rig_layout.json).

Built with the foxglove-sdk's layout types (``foxglove.layouts``, no rclpy): a 3D panel on the
rig, the parameters panel, roll/pitch/yaw plots of reference, estimate and truth, the
commands and rotor thrusts, diagnostics, and the Trigger services. Regenerate the file with

    python -m heli_bringup.live_view_layout src/heli_bringup/foxglove/heli_rig_layout.json

(the package test checks the shipped file equals this module's output).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from heli_bringup import live_view_channels as C
from heli_bringup import live_view_scene as S
from heli_msgs_py import topics as T
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES, ROTOR_STATE_NAMES

LAYOUT_FILE = "heli_rig_layout.json"
COLORS = {"reference": "#4e79ff", "estimate": "#e15759", "truth": "#59a14f", "triad": "#b07aa1"}


def _series(path: str, label: str, color: str | None = None, dashed: bool = False) -> fl.PlotSeries:
    return fl.PlotSeries(value=path, label=label, color=color, enabled=True, timestamp_method="headerStamp",
                         line_style="dashed" if dashed else None)


def _plot(title: str, series: list[fl.PlotSeries], y_label: str) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=series, show_legend=True, legend_display="floating",
                                                          show_x_axis_labels=True, show_y_axis_labels=True, is_synced=True,
                                                          x_axis_val="timestamp", time_window_mode="sliding",
                                                          following_view_width=20.0, y_axis_label=y_label))


def angle_plot(axis: str) -> fl.PlotPanel:
    """Reference, estimate and truth of one axis (deg), from /live_view/rpy_deg."""
    return _plot(f"{axis} (deg)", [
        _series(f"{C.RPY_TOPIC}.reference.{axis}", "reference", COLORS["reference"], dashed=True),
        _series(f"{C.RPY_TOPIC}.estimate.{axis}", "estimate (CEKF)", COLORS["estimate"]),
        _series(f"{C.RPY_TOPIC}.truth.{axis}", "ground truth (sim)", COLORS["truth"]),
    ], "deg")


def triad_plot(k: int, axis: str) -> fl.PlotPanel:
    """The estimate against TRIAD alone (rad): the comparison on hardware, where no truth exists."""
    xyz = "xyz"[k]
    return _plot(f"{axis}: CEKF vs TRIAD (rad)", [
        _series(f"{T.absolute(T.ATTITUDE_RPY)}.vector.{xyz}", "estimate (CEKF)", COLORS["estimate"]),
        _series(f"{T.absolute(T.TRIAD_RPY)}.vector.{xyz}", "TRIAD", COLORS["triad"]),
    ], "rad")


def _stack(*panels: fl.BasePanel, proportions: tuple[float, ...] | None = None) -> fl.SplitContainer:
    props = proportions or (1.0,) * len(panels)
    return fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=p, content=c) for p, c in zip(props, panels, strict=True)])


def three_d() -> fl.ThreeDeePanel:
    """The rig seen from the front-left, the rig frame fixed, z up."""
    return fl.ThreeDeePanel(title="rig (estimate solid, truth green, reference blue)", config=fl.ThreeDeeConfig(
        camera_state=fl.ThreeDeeCameraState(distance=2.2, perspective=True, phi=65.0, theta_offset=35.0,
                                            target=(0.0, 0.0, 0.0), target_offset=(0.0, 0.0, 0.0),
                                            target_orientation=(0.0, 0.0, 0.0, 1.0), fovy=45.0, near=0.01, far=100.0),
        follow_tf=S.RIG, follow_mode="follow-pose",
        topics={C.SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
        layers={"grid": fl.BaseRendererGridLayerSettings(visible=True, layer_id="foxglove.Grid", frame_id=S.RIG, size=2.0,
                                                          divisions=20, position=(0.0, 0.0, -0.6))},
    ))


def layout() -> fl.Layout:
    """The live_view layout."""
    cmd = T.absolute(T.ACTUATOR_CMD)
    rotor = T.absolute(T.ROTOR_STATE)
    commands = _plot("commands U_lat, U_lon, U_ped", [
        _series(f"{cmd}.position[{k}]", f"U_{name[:3]}") for k, name in enumerate(ACTUATOR_CHANNELS) if name != "collective"
    ], "model input")
    collective = _plot("collective U_col", [_series(f"{cmd}.position[0]", "U_col")], "model input")
    thrust = _plot("rotor thrust (sim)", [
        _series(f"{rotor}.position[{ROTOR_STATE_NAMES.index(n)}]", n) for n in ("T_mr", "T_tr")
    ], "N")
    error = _plot("estimate - truth (deg)", [
        _series(f"{C.RPY_TOPIC}.estimate_error.{a}", a) for a in AXES
    ], "deg")
    diagnostics = _stack(fl.DiagnosticsSummaryPanel(config=fl.DiagnosticsSummaryConfig(topic_to_render=T.DIAGNOSTICS,
                                                                                       sort_by_level=True)),
                         fl.DiagnosticsDetailPanel(config=fl.DiagnosticsDetailConfig(topic_to_render=T.DIAGNOSTICS)))
    services = _stack(*(fl.ServiceCallPanel(title=f"{node} ~/reset", config=fl.ServiceCallConfig(
        service_name=f"{T.NAMESPACE}/{node}/reset", request_payload="{}", button_text=f"reset {node}"))
        for node in (T.CONTROLLER_NODE, T.PLANT_NODE)),
        fl.ServiceCallPanel(title="interface ~/clear_failsafe (hardware)", config=fl.ServiceCallConfig(
            service_name=f"{T.NAMESPACE}/{T.INTERFACE_NODE}/clear_failsafe", request_payload="{}", button_text="clear fail-safe")))
    tabs = fl.TabContainer(tabs=[
        fl.TabItem(title="attitude", content=_stack(*(angle_plot(a) for a in AXES))),
        fl.TabItem(title="estimator", content=_stack(error, *(triad_plot(k, a) for k, a in enumerate(AXES)))),
        fl.TabItem(title="commands", content=_stack(commands, collective, thrust)),
        fl.TabItem(title="diagnostics", content=diagnostics),
        fl.TabItem(title="services", content=services),
    ])
    left = _stack(three_d(), fl.ParametersPanel(title="parameters (/heli/pid.roll.p ...)"), proportions=(3.0, 2.0))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=2.0, content=left),
                                                                       fl.SplitItem(proportion=3.0, content=tabs)]))


def layout_json() -> str:
    """The layout as the shipped file holds it (indented, newline at the end)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Write the layout to the given file (or stdout)."""
    args = sys.argv[1:] if argv is None else argv
    if args:
        Path(args[0]).write_text(layout_json())
    else:
        sys.stdout.write(layout_json())


if __name__ == "__main__":
    main()
