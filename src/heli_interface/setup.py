from glob import glob

from setuptools import find_packages, setup

package_name = "heli_interface"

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
    description=(
        "Real rig interface: serial (Arduino) and I2C (Raspberry Pi) backends, calibration, "
        "actuator mapping, fail-safe watchdog, calibration tool."
    ),
    license="Apache-2.0",
    # pytest runs `colcon test` (colcon picks its pytest step from these): tests_require as the
    # Jazzy `ros2 pkg create` template writes it, extras_require for setuptools >= 72
    tests_require=["pytest"],
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "interface_node = heli_interface.interface_node:main",
            "calibrate = heli_interface.calibrate:main",
            "firmware_emulator = heli_interface.firmware_emulator:main",
        ],
        # backend.type -> class (heli_msgs_py.plugins; docs/ARCHITECTURE.md "The three roles")
        "heli_rig.backends": [
            "serial = heli_interface.serial_backend:SerialBackend",
            "i2c = heli_interface.i2c:PiI2CBackend",
        ],
    },
)
