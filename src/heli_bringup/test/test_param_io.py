"""param_io: the ros2 param dump/load file form and value typing (pure)."""

from __future__ import annotations

import pytest
import yaml

from heli_bringup import param_io


def test_nest_and_flatten_are_inverse() -> None:
    flat = {"roll.p": 30.0, "roll.i": 0.5, "driver.lateral.gain": -1.0, "sample_period": 0.02, "names": ["a", "b"]}
    tree = param_io.nest(flat)
    assert tree["driver"]["lateral"]["gain"] == -1.0 and tree["roll"] == {"i": 0.5, "p": 30.0}
    assert param_io.flatten(tree) == flat


def test_dump_loads_back_with_types_kept() -> None:
    flat = {"roll.p": 30.0, "seed": 3, "on": True, "frame_id": "imu_link", "sep": "", "rpy": [0.0, 0.1, -0.2],
            "order": ["esc", "tail_servo"], "empty_ok": "fig_4_13"}
    text = param_io.dump("/heli/pid", flat)
    assert list(yaml.safe_load(text)) == ["/heli/pid"]
    back = param_io.load(text, "/heli/pid")
    assert back == flat
    assert all(type(back[k]) is type(v) for k, v in flat.items())


def test_infinity_does_not_survive_the_ros2param_typing() -> None:
    # what ros2 param load does to a dumped .inf: the reason our nodes hold no non-finite value
    text = param_io.dump("/heli/pid", {"roll.i_clamp_max": float("inf")})
    assert param_io.load(text, "/heli/pid") == {"roll.i_clamp_max": "inf"}


def test_load_takes_the_wildcard_block_and_refuses_a_file_without_the_node() -> None:
    text = "/**:\n  ros__parameters:\n    rate_hz: 50.0\n"
    assert param_io.load(text, "/heli/interface") == {"rate_hz": 50.0}
    with pytest.raises(ValueError, match="no ros__parameters for /heli/pid"):
        param_io.load("/heli/cekf:\n  ros__parameters:\n    a: 1\n", "/heli/pid")
