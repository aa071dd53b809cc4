"""ament_python package marsnav_ros: the ROS 2 nodes of marsnav (thin shells over marsnav).

Besides the nodes it installs, under ``share/marsnav_ros``, everything the launch files default
to: the launch files, the parameters and bridge YAMLs (``config/``), the shipped world in both
Gazebo flavours (``worlds/``, from the repository's ``sdf/``) and the shipped policies
(``models/``: each ``.npz`` with its ``.json`` metadata, from the repository's ``models/``).
Build it from the marsnav repository (``ros_nodes/`` beside ``sdf/`` and ``models/``).
"""

import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "marsnav_ros"
share = "share/" + package_name

# colcon runs this file with the package directory as the working directory; the world and the
# policies live one level up, in the repository (paths stay relative, as data_files expects).
WORLDS = ["../sdf/mars_world.sdf", "../sdf/mars_world_fortress.sdf"]
POLICIES = sorted(glob("../models/*.npz"))
POLICY_METADATA = [str(Path(p).with_suffix(".json")) for p in POLICIES]

missing = [p for p in WORLDS + POLICY_METADATA if not Path(p).is_file()]
if not POLICIES or missing:
    sys.exit(f"marsnav_ros: {', '.join(missing) or '../models/*.npz'} not found: build the package "
             "from the marsnav repository (ros_nodes/ beside sdf/ and models/)")

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        (share, ["package.xml"]),
        (share + "/launch", glob("launch/*.launch.py")),
        (share + "/config", glob("config/*.yaml")),
        (share + "/worlds", WORLDS),
        (share + "/models", POLICIES + POLICY_METADATA),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="marsnav",
    maintainer_email="marsnav@example.com",
    description="marsnav ROS 2 nodes: obstacle_detector, motion_command, command_watchdog, sim",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "obstacle_detector = marsnav_ros.obstacle_detector:main",
            "motion_command = marsnav_ros.motion_command:main",
            "command_watchdog = marsnav_ros.command_watchdog:main",
            "sim = marsnav_ros.sim:main",
        ],
    },
)
