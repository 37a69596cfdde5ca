"""Channel order of multi-valued JointState topics (one place for each fact)."""

from __future__ import annotations

# actuator_cmd: dimensionless model inputs U_col, U_lat, U_lon, U_ped (thesis eq. 3.13)
ACTUATOR_CHANNELS: tuple[str, ...] = ("collective", "lateral", "longitudinal", "pedal")
COLLECTIVE, LATERAL, LONGITUDINAL, PEDAL = range(4)

# Attitude axes, in the order of attitude_rpy / attitude_ref (x, y, z)
AXES: tuple[str, ...] = ("roll", "pitch", "yaw")

# rotor_state: main-rotor thrust (N), main-rotor flapping (rad), flybar flapping (rad),
# tail-rotor thrust (N), induced inflow (m/s)
ROTOR_STATE_NAMES: tuple[str, ...] = (
    "T_mr",
    "beta_1c",
    "beta_1s",
    "flybar_c",
    "flybar_d",
    "T_tr",
    "v_i",
)

# pid_state: one JointState per message; name = fields below prefixed by axis,
# e.g. "roll.error". Values in position[].
PID_STATE_FIELDS: tuple[str, ...] = (
    "reference",
    "measurement",
    "error",
    "p",
    "i",
    "d",
    "output",
    "saturated",
)


def pid_state_names() -> list[str]:
    """All ``<axis>.<field>`` names of a pid_state message, axis-major."""
    return [f"{a}.{f}" for a in AXES for f in PID_STATE_FIELDS]
