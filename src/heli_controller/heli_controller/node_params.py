"""The controller node's parameters as specs (no rclpy): the shell's, every registered controller's
(heli_controller.controller.all_specs) and the excitation's, with their defaults and finite ranges.
The offline closed loop (config.load_params) starts from the same defaults, so params files hold
only what differs."""

from __future__ import annotations

from typing import Any

from heli_controller import controller as ctl
from heli_controller.config import SAMPLE_PERIOD_RANGE, STALE_SAMPLES_RANGE, START_TIME_MAX
from heli_controller.profiles import PROFILE_NAMES
from heli_msgs_py import shell_offset, topics
from heli_msgs_py.shell_kit import diagnostics_period_spec, stamp_window_spec
from heli_msgs_py.spec import Spec, describe, in_range, one_of

RATE_SOURCES: dict[str, str] = {"imu": topics.IMU_DATA, "vector3": topics.GROUND_TRUTH_RATES}  # rates.source -> topic


def param_specs() -> list[Spec]:
    """All parameters of the controller node with their defaults and finite ranges (config/pid.yaml holds only what differs):
    the shell's, then every registered controller's config block (controller.all_specs)."""
    specs = [
        Spec(ctl.TYPE_PARAM, ctl.DEFAULT_TYPE, f"controller implementation: one of {list(ctl.types())} (set at start; "
                  "entry-point group heli_rig.controllers)", one_of(*ctl.types()), read_only=True),
        Spec("rates.source", "imu", f"body rates of controllers that use them: one of {list(RATE_SOURCES)} "
                  f"({RATE_SOURCES}; remap the topic to change it)", one_of(*RATE_SOURCES), read_only=True),
    ]
    specs += ctl.all_specs()
    specs += excitation_specs()
    specs += [
        Spec("reference.profile", "zero", f"reference source: one of {list(PROFILE_NAMES)}", one_of(*PROFILE_NAMES)),
        Spec("reference.start_time", -1.0, "ROS time (s) at which the profile starts; < 0 = first attitude after selection",
                  in_range(-1.0, START_TIME_MAX)),
        Spec("sample_period", 0.02, "nominal attitude period Ts (s): first-sample dt, stale window unit, stale check timer",
                  in_range(*SAMPLE_PERIOD_RANGE)),
        Spec("stale_samples", 3, "attitude older than stale_samples * sample_period (node clock) stops the output",
                  in_range(*STALE_SAMPLES_RANGE)),
        stamp_window_spec("attitude"),
        *shell_offset.specs("attitude"),
        diagnostics_period_spec(),
    ]  # fmt: skip
    return specs


def excitation_specs() -> list[Spec]:
    """excitation.* (heli_controller.excitation): added at the actuator, u = u_PID + u_exc, saturated."""
    from heli_controller import excitation as ex

    return [
        Spec("excitation.profile", "none", f"identification excitation added to the command: one of {list(ex.PROFILE_NAMES)}",
                  one_of(*ex.PROFILE_NAMES)),
        Spec("excitation.channels", "attitude", f"excited inputs: one of {list(ex.CHANNEL_SETS)} or a comma list of channels",
                  ex.check_channels),
        Spec("excitation.amplitude", 1.0, "multiplier of the per-channel amplitudes (excitation.DEFAULT_AMPLITUDE)",
                  in_range(*ex.SCALE_RANGE)),
        Spec("excitation.pulse", 0.5, "s, doublet / 3211 unit pulse width", in_range(*ex.PULSE_RANGE)),
        Spec("excitation.period", 20.0, "s, multisine period (lowest frequency 1/period) / chirp sweep length",
                  in_range(*ex.PERIOD_RANGE)),
        Spec("excitation.duration", 3600.0, "s of excitation, then none", in_range(*ex.DURATION_RANGE)),
        Spec("excitation.delay", 3.0, "s after the start before the excitation begins (hold and alignment first)",
                  in_range(0.0, 600.0)),
        Spec("excitation.start_time", -1.0, "ROS time (s) of the start; < 0 = first attitude after selection",
                  in_range(-1.0, START_TIME_MAX)),
    ]


def excitation_of(values: dict[str, Any]):  # -> heli_controller.excitation.Excitation
    """The Excitation the excitation.* parameters describe."""
    from heli_controller import excitation as ex

    return ex.Excitation(values["excitation.profile"], ex.parse_channels(values["excitation.channels"]), values["excitation.amplitude"],
                         values["excitation.pulse"], values["excitation.period"], values["excitation.duration"])


if __name__ == "__main__":
    print(describe(param_specs()))  # python -m heli_controller.node_params: every parameter
