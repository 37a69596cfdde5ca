"""Every package.xml declares what its code imports (rosdep keys), and nothing it does not use.

Pure Python (no ROS): parses each manifest and the AST of each package's Python files.
- installed code (``<pkg>/<pkg>/**.py``, ``launch/*.py``): every import is a ``depend`` or
  ``exec_depend``;
- tests (``<pkg>/test/**.py``; for heli_system_tests every ``.py`` in tests/ but setup.py):
  every import is a ``depend``, ``exec_depend`` or ``test_depend``;
- a declared library key that no file imports fails too, unless :data:`NOT_IMPORTED` says why
  it is needed (run time, not an import);
- workspace packages import each other only downwards (:data:`LAYERS`), with no exception
  (issue 12 moved the simulated board to heli_msgs_py and the offline closed loop to heli_bringup).
setup.py (setuptools: implied by build_type ament_python) and bench/ scripts (not installed,
run by hand) are not checked.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS_PKG = "heli_system_tests"

# Import name -> rosdep key. System keys where rosdistro's rosdep/python.yaml has one (apt on
# Debian/Ubuntu), ``python3-<name>-pip`` keys for PyPI-only modules (its naming rule for pip keys).
IMPORT_KEYS: dict[str, str] = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "serial": "python3-serial",
    "smbus2": "python3-smbus2",  # apt python3-smbus2 (Debian, Ubuntu >= jammy); pip: python3-smbus2-pip
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip",
    # rosdistro has no key for mcap alone; the pip package mcap-ros2-support depends on mcap
    "mcap": "mcap-ros2-support",
    "mcap_ros2": "mcap-ros2-support",
    "pytest": "python3-pytest",
    "ahrs": "python3-ahrs-pip",
    "imufusion": "python3-imufusion-pip",  # no rule in rosdistro yet: a local rosdep source must add it
    "ruff": "python3-ruff-pip",
    "foxglove": "python3-foxglove-sdk-pip",  # PyPI foxglove-sdk (live_view); pip key by the naming rule
}

# ROS packages: the import name is the package name (rosdep resolves them from the distribution).
ROS_PACKAGES = frozenset({
    "ament_index_python", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "launch", "launch_ros",
    "rcl_interfaces", "rclpy", "rosgraph_msgs", "rosidl_runtime_py", "sensor_msgs", "std_msgs", "std_srvs",
})

# Declared keys that no Python file imports, and why each package needs them.
NOT_IMPORTED: dict[str, dict[str, str]] = {
    "heli_bringup": {
        "heli_interface": "launch_rig and rig.launch.py start interface_node",
    },
    "heli_msgs_py": {
        "rmw_fastrtps_cpp": "heli_msgs_py.dds sets RMW_IMPLEMENTATION=rmw_fastrtps_cpp for our processes",
    },
    TESTS_PKG: {
        "heli_interface": "the tests run interface_node, calibrate and firmware_emulator as processes",
        "heli_estimator": "the tests run cekf_node as a process",
        "heli_model_sim": "the tests run plant_node as a process",
        "heli_controller": "the tests run pid_node as a process",
        "rmw_fastrtps_cpp": "conftest.py sets RMW_IMPLEMENTATION=rmw_fastrtps_cpp",
        "heli_sysid": "test_workspace checks its install layout and executables",
    },
}

# Which workspace packages a package's code may import: the contract (heli_msgs_py) at the
# bottom, the four role packages on it, bringup and the system tests on top (DESIGN.md).
_ROLE = frozenset({"heli_msgs_py"})
LAYERS: dict[str, frozenset[str]] = {
    "heli_msgs_py": frozenset(),
    "heli_interface": _ROLE,
    "heli_estimator": _ROLE,
    # firmware in the loop (issue 22): hil_node is the board's side of interface_node's wire (the
    # protocol's framing, the actuator map's inverse, the pty device); heli_interface imports no simulation
    "heli_model_sim": _ROLE | {"heli_interface"},
    "heli_controller": _ROLE,
    "heli_bringup": frozenset({"heli_msgs_py", "heli_interface", "heli_estimator", "heli_model_sim", "heli_controller"}),
    # system identification (issue 16): reads bags (heli_bringup), fits the plant core, runs the offline loop
    "heli_sysid": frozenset({"heli_msgs_py", "heli_interface", "heli_estimator", "heli_model_sim", "heli_controller", "heli_bringup"}),
    TESTS_PKG: frozenset({"heli_msgs_py", "heli_interface", "heli_estimator", "heli_model_sim", "heli_controller", "heli_bringup",
                          "heli_sysid"}),
}

DEP_TAGS = ("depend", "build_depend", "build_export_depend", "exec_depend", "test_depend", "buildtool_depend")


@dataclass
class Package:
    """One colcon package: its manifest and its Python files by role."""

    name: str
    path: Path
    deps: dict[str, set[str]]
    run_files: list[Path] = field(default_factory=list)
    test_files: list[Path] = field(default_factory=list)
    own_modules: set[str] = field(default_factory=set)

    @property
    def run_keys(self) -> set[str]:
        """Keys available to installed code."""
        return self.deps["depend"] | self.deps["exec_depend"]

    @property
    def test_keys(self) -> set[str]:
        """Keys available to tests."""
        return self.run_keys | self.deps["test_depend"]


def _py_files(d: Path) -> list[Path]:
    skip = {"__pycache__", "node_modules"}  # node_modules: the live view's JavaScript test client (npm)
    return sorted(p for p in d.rglob("*.py") if not skip & set(p.parts)) if d.is_dir() else []


def load_package(manifest: Path) -> Package:
    """Parse ``manifest`` and find the package's Python files."""
    root = ET.parse(manifest).getroot()
    name = root.findtext("name")
    deps = {t: {(e.text or "").strip() for e in root.findall(t)} for t in DEP_TAGS}
    d = manifest.parent
    pkg = Package(name, d, deps)
    if name == TESTS_PKG:
        pkg.test_files = [p for p in _py_files(d) if p.name != "setup.py"]
        pkg.own_modules = {p.stem for p in d.glob("*.py")} | {p.name for p in d.iterdir() if p.is_dir()}
    else:
        pkg.run_files = _py_files(d / name) + sorted((d / "launch").glob("*.py"))
        pkg.test_files = _py_files(d / "test")
        pkg.own_modules = {name}
    return pkg


def packages() -> list[Package]:
    """Every package of the workspace: src/* and tests/."""
    return [load_package(m) for m in [*sorted(ROOT.glob("src/*/package.xml")), ROOT / "tests" / "package.xml"]]


def imports(path: Path) -> set[str]:
    """Top-level names of the absolute imports in ``path`` (anywhere in the file, lazy ones
    too), and of modules it runs as ``[..., "-m", "module", ...]`` (e.g. ``python -m ruff``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.List | ast.Tuple):
            for a, b in zip(node.elts, node.elts[1:], strict=False):
                if isinstance(a, ast.Constant) and a.value == "-m" and isinstance(b, ast.Constant) and isinstance(b.value, str):
                    names.add(b.value.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"__future__"}


WORKSPACE = frozenset(LAYERS)


def key_of(name: str) -> str | None:
    """rosdep key of an import name (None: not in the table)."""
    if name in WORKSPACE or name in ROS_PACKAGES:
        return name
    return IMPORT_KEYS.get(name)


PACKAGES = packages()
IDS = [p.name for p in PACKAGES]


def _used(pkg: Package, files: list[Path]) -> dict[str, set[str]]:
    """rosdep key -> files (relative) importing it; unknown import names under '?name'."""
    used: dict[str, set[str]] = {}
    for f in files:
        for name in imports(f) - pkg.own_modules:
            key = key_of(name) or f"?{name}"
            used.setdefault(key, set()).add(str(f.relative_to(ROOT)))
    return used


def test_every_workspace_package_is_checked():
    assert sorted(IDS) == sorted(LAYERS), "a package was added or renamed: give it a row in LAYERS"
    for p in PACKAGES:
        assert p.run_files or p.test_files, f"{p.name}: no Python files found at {p.path}"


@pytest.mark.parametrize("pkg", PACKAGES, ids=IDS)
def test_every_import_has_a_rosdep_key(pkg: Package):
    unknown = {k: v for k, v in _used(pkg, pkg.run_files + pkg.test_files).items() if k.startswith("?")}
    assert not unknown, f"{pkg.name}: imports without a rosdep key in IMPORT_KEYS / ROS_PACKAGES: {unknown}"


@pytest.mark.parametrize("pkg", PACKAGES, ids=IDS)
def test_installed_code_imports_are_run_dependencies(pkg: Package):
    missing = {k: sorted(v) for k, v in _used(pkg, pkg.run_files).items() if not k.startswith("?") and k not in pkg.run_keys}
    assert not missing, f"{pkg.name}/package.xml lacks <exec_depend> (or <depend>) for {missing}"


@pytest.mark.parametrize("pkg", PACKAGES, ids=IDS)
def test_test_imports_are_declared(pkg: Package):
    missing = {k: sorted(v) for k, v in _used(pkg, pkg.test_files).items() if not k.startswith("?") and k not in pkg.test_keys}
    assert not missing, f"{pkg.name}/package.xml lacks <test_depend> for {missing}"


@pytest.mark.parametrize("pkg", PACKAGES, ids=IDS)
def test_no_declared_dependency_is_unused(pkg: Package):
    used = set(_used(pkg, pkg.run_files + pkg.test_files))
    declared = pkg.test_keys | pkg.deps["build_depend"]
    why = NOT_IMPORTED.get(pkg.name, {})
    unused = sorted(declared - used - set(why))
    assert not unused, f"{pkg.name}/package.xml declares {unused}, which nothing imports (or say why in NOT_IMPORTED)"
    stale = sorted(set(why) - declared)
    assert not stale, f"NOT_IMPORTED[{pkg.name!r}] names {stale}, which package.xml does not declare"


@pytest.mark.parametrize("pkg", PACKAGES, ids=IDS)
def test_test_only_imports_are_not_run_dependencies(pkg: Package):
    """A key only tests import belongs in <test_depend>, so a run-time install stays lean."""
    run_used = set(_used(pkg, pkg.run_files)) | set(NOT_IMPORTED.get(pkg.name, {}))
    test_only = sorted((pkg.run_keys - run_used) & set(_used(pkg, pkg.test_files)))
    assert not test_only, f"{pkg.name}: {test_only} are imported by tests only: <test_depend>, not <exec_depend>"


def test_system_tests_depend_on_every_package():
    """test_workspace checks every package's install, and colcon orders by dependencies: the
    system tests (the node tests, CPU hungry) run after every package's own tests, alone."""
    tests_pkg = next(p for p in PACKAGES if p.name == TESTS_PKG)
    missing = sorted({p.name for p in PACKAGES} - {TESTS_PKG} - tests_pkg.test_keys)
    assert not missing, f"tests/package.xml: add <test_depend> for {missing}"


def test_workspace_imports_point_downwards():
    wrong: dict[tuple[str, str], list[str]] = {}
    for p in PACKAGES:
        for key, files in _used(p, p.run_files + p.test_files).items():
            if key in WORKSPACE and key not in LAYERS[p.name]:
                wrong[(p.name, key)] = sorted(files)
    assert not wrong, f"imports against the package layering (LAYERS): {wrong}"


def test_declared_workspace_dependencies_point_downwards():
    """package.xml too: no package declares a workspace package above or beside it (e.g.
    heli_interface or heli_controller on heli_model_sim), whatever the reason."""
    wrong = {p.name: sorted(k for t in DEP_TAGS for k in p.deps[t] if k in WORKSPACE and k not in LAYERS[p.name])
             for p in PACKAGES}
    wrong = {k: v for k, v in wrong.items() if v}
    assert not wrong, f"package.xml dependencies against the package layering (LAYERS): {wrong}"


def test_import_scan_sees_lazy_and_nested_imports(tmp_path):
    """The scan must see imports inside functions (the nodes import rclpy lazily in places) and
    modules run with ``-m``, and skip the standard library and relative imports."""
    f = tmp_path / "m.py"
    f.write_text("import os\nfrom . import sib\ndef g():\n    from rosbags.rosbag2 import Writer\n    import numpy.linalg as la\n"
                 "cmd = [sys.executable, '-m', 'ruff', 'check']\n")
    assert imports(f) == {"rosbags", "numpy", "ruff"}
