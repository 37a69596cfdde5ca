"""heli_system_tests: the node and graph tests of tests/ as a colcon package (installs no module).

`colcon test` runs pytest in tests/ with the repository's pytest configuration (pyproject.toml:
importlib import mode, pythonpath = tests, conftest.py's loopback DDS and per-session domain id).
"""

from setuptools import setup

package_name = "heli_system_tests"

setup(
    name=package_name,
    version="0.1.0",
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="heli rig developers",
    maintainer_email="heli-rig@example.com",
    description="Node, graph and workspace tests of the heli rig: real processes over Fast DDS on loopback.",
    license="Apache-2.0",
    # pytest runs `colcon test` (see the package setup.py files)
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": []},
)
