import math

import numpy as np
import pytest

from heli_msgs_py import quaternion as quat
from heli_msgs_py.kinematics import body_rates, euler_rates


def test_euler_rates_zyx():
    assert euler_rates([0.0, 0.0, 0.0], [0.1, 0.2, 0.3]) == pytest.approx([0.1, 0.2, 0.3])
    # pure yaw rate about body z at roll 90 deg shows up as pitch rate -r
    assert euler_rates([math.pi / 2, 0.0, 0.0], [0.0, 0.0, 0.3]) == pytest.approx([0.0, -0.3, 0.0], abs=1e-12)


def test_body_rates_match_the_quaternion_of_two_nearby_attitudes():
    """An independent source: w = 2 vec(conj(q0) q1) / dt for q of rpy and rpy + euler_dot dt (FLU body rates)."""
    rng = np.random.default_rng(3)
    dt = 1e-6
    for _ in range(20):
        rpy = rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0])
        de = rng.normal(size=3)
        q0 = quat.from_euler_zyx(*rpy)
        q1 = quat.from_euler_zyx(*(rpy + de * dt))
        w = 2.0 * quat.multiply(quat.conjugate(q0), q1)[1:] / dt
        assert body_rates(rpy, de) == pytest.approx(w, rel=1e-4, abs=1e-5)


def test_body_rates_invert_euler_rates_row_by_row():
    rng = np.random.default_rng(4)
    rpy = rng.uniform(-1.2, 1.2, size=(50, 3))
    w = rng.normal(size=(50, 3))
    de = euler_rates(rpy, w)
    assert de.shape == (50, 3)
    assert body_rates(rpy, de) == pytest.approx(w, abs=1e-12)
    # a yaw rate at pitch 10 deg is a body roll rate of -sin(10 deg) times it (the gimbal's yaw-roll kinematics)
    assert body_rates([0.0, math.radians(10.0), 0.0], [0.0, 0.0, 1.0])[0] == pytest.approx(-math.sin(math.radians(10.0)))
