"""A distribution outside the heli rig workspace that adds role implementations by entry points
only (docs/ARCHITECTURE.md "The three roles"): scripts/setup.sh installs it into .venv (editable),
as a user would install a third-party plug-in. Test-only: the suite runs every registered type."""

from setuptools import setup

setup(
    name="heli-rig-example-plugins",
    version="0.1.0",
    packages=["heli_rig_example_plugins"],
    description="Worked example of heli rig plug-ins: one module + one entry-point line each.",
    license="Apache-2.0",
    entry_points={
        "heli_rig.estimators": [
            "madgwick = heli_rig_example_plugins.madgwick:MadgwickEstimator",
        ],
        "heli_rig.controllers": [
            "pd = heli_rig_example_plugins.pd_controller:PdController",
        ],
    },
)
