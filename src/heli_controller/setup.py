from glob import glob

from setuptools import find_packages, setup

package_name = "heli_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="heli rig developers",
    maintainer_email="heli-rig@example.com",
    description="Discrete PID attitude controller with live-tunable parameters and reference profiles.",
    license="Apache-2.0",
    # pytest runs `colcon test` (colcon picks its pytest step from these): tests_require as the
    # Jazzy `ros2 pkg create` template writes it, extras_require for setuptools >= 72
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "controller_node = heli_controller.controller_node:main",
            "pid_node = heli_controller.controller_node:main",  # alias: the name before controller.type
        ],
        # controller.type -> class (heli_msgs_py.plugins; docs/ARCHITECTURE.md "The three roles")
        "heli_rig.controllers": [
            "pid = heli_controller.pid_controller:PidController",
            "lqr = heli_controller.lqr:LqrController",
        ],
    },
)
