from glob import glob

from setuptools import find_packages, setup

package_name = "heli_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml")),
        (f"share/{package_name}/launch", glob("launch/*.launch.py")),
        (f"share/{package_name}/foxglove", glob("foxglove/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="heli rig developers",
    maintainer_email="heli-rig@example.com",
    description="Parameter files, graph launcher, rosbag2 recorder and offline review report.",
    license="Apache-2.0",
    # pytest runs `colcon test` (colcon picks its pytest step from these): tests_require as the
    # Jazzy `ros2 pkg create` template writes it, extras_require for setuptools >= 72
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "launch_rig = heli_bringup.launcher:main",
            "recorder = heli_bringup.recorder_node:main",
            "review = heli_bringup.review:main",
            "param = heli_bringup.param_cli:main",
            "live_view = heli_bringup.live_view_node:main",
            "tune = heli_bringup.tune:main",
        ],
    },
)
