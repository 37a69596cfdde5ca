"""The red-team's hostile model files (issue 21), written into a folder: one generator for the unit
tests here and the CLI runs of tests/faults/test_faults_cli_bad_input.py.

``CASES``: name -> (writer(folder) -> path, a substring the one-line error must hold).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import yaml

from heli_model_sim.model_params import default_model_file


def _doc() -> dict:
    return yaml.safe_load(default_model_file().read_text())


def _with(edit: Callable[[dict], None], name: str) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        d = _doc()
        edit(d)
        p = folder / f"{name}.yaml"
        p.write_text(yaml.safe_dump(d, sort_keys=False))
        return p

    return write


def _text(text: str | bytes, name: str) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        p = folder / name
        p.write_bytes(text.encode() if isinstance(text, str) else text)
        return p

    return write


def _set(sec: str, key: str, value, index: int | None = None) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        if index is None:
            d[sec][key] = value
        else:
            d[sec][key][index] = value

    return edit


def _alias_bomb(folder: Path) -> Path:
    """Billion laughs: 9 levels of 9 aliases, 10^9 leaves from ~1 kB."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    lines.append("body: *a8")
    p = folder / "alias_bomb.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _big(folder: Path) -> Path:
    """A valid model followed by 50 MB of real YAML (a long list): parsing it took 27 s."""
    p = folder / "big.yaml"
    with open(p, "w") as f:
        f.write(default_model_file().read_text())
        f.write("padding:\n")
        row = "  - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n"
        f.write(row * (50_000_000 // len(row)))
    return p


def _dir(folder: Path) -> Path:
    p = folder / "a_directory.yaml"
    p.mkdir()
    return p


CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "negative_ixx": (_with(_set("body", "inertia_cg", -0.003, 0), "negative_ixx"), "body.inertia_cg"),
    "non_pd_inertia": (_with(_set("body", "inertia_cg", [0.003, 0.0085, 0.0075, 0.008, 0.0, 0.0]), "non_pd"),
                       "not positive definite"),
    "inertia_1e308": (_with(_set("body", "inertia_cg", 1e308, 1), "inertia_1e308"), "body.inertia_cg"),
    "rotor_speed_1e308": (_with(_set("main_rotor", "speed", 1e308), "speed_1e308"), "main_rotor.speed"),
    "nan_mass": (_with(_set("body", "mass", float("nan")), "nan_mass"), "body.mass: must be finite"),
    "string_radius": (_with(_set("main_rotor", "radius", "thirty centimetres"), "string_radius"),
                      "main_rotor.radius: expected a number"),
    "missing_key": (_with(lambda d: d["main_rotor"].pop("speed"), "missing_key"), "missing main_rotor.speed"),
    "alias_bomb": (_alias_bomb, "alias"),
    "python_tag": (_text('body: !!python/object/apply:os.system ["touch /tmp/heli_pwned"]\n', "python_tag.yaml"),
                   "python/object"),
    "list_root": (_text("- environment\n- body\n", "list_root.yaml"), "mapping at the top level"),
    "empty": (_text("", "empty.yaml"), "empty file"),
    "binary": (_text(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe\x00\x01", "binary.yaml"), "not UTF-8"),
    "dev_zero": (lambda folder: Path("/dev/zero"), "more than the 1048576 bytes"),
    "directory": (_dir, "is a directory"),
    "missing_path": (lambda folder: folder / "no_such_model.yaml", "no such file"),
    "50_MB": (_big, "bytes, more than the 1048576 accepted"),
}
