from setuptools import find_packages, setup

package_name = "heli_msgs_py"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", ["config/actuator_limits.yaml", "config/fastdds_profiles.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="heli rig developers",
    maintainer_email="heli-rig@example.com",
    description="heli rig contract in code: topics, QoS, channels, frames, units, converters.",
    license="Apache-2.0",
    # pytest runs `colcon test` (colcon picks its pytest step from these): tests_require as the
    # Jazzy `ros2 pkg create` template writes it, extras_require for setuptools >= 72
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [],
    },
)
