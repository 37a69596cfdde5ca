from glob import glob

from setuptools import find_packages, setup

package_name = "heli_estimator"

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
    description="CEKF attitude estimator (TRIAD + gyro propagation): numpy core and node.",
    license="Apache-2.0",
    # pytest runs `colcon test` (colcon picks its pytest step from these): tests_require as the
    # Jazzy `ros2 pkg create` template writes it, extras_require for setuptools >= 72
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "estimator_node = heli_estimator.cekf_node:main",
            "cekf_node = heli_estimator.cekf_node:main",  # alias: the name before estimator.type
        ],
        # estimator.type -> class (heli_msgs_py.plugins; docs/ARCHITECTURE.md "The three roles")
        "heli_rig.estimators": [
            "eskf = heli_estimator.eskf_estimator:EskfEstimator",
            "cekf = heli_estimator.cekf_estimator:CekfEstimator",
            "triad_only = heli_estimator.triad_estimator:TriadOnlyEstimator",
            "gyro_only = heli_estimator.gyro_estimator:GyroOnlyEstimator",
        ],
    },
)
