"""ament_python package marsnav_ros: the ROS 2 nodes of marsnav (thin shells over marsnav)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "marsnav_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="marsnav",
    maintainer_email="marsnav@example.com",
    description="marsnav ROS 2 nodes: obstacle_detector, motion_command, sim",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "obstacle_detector = marsnav_ros.obstacle_detector:main",
            "motion_command = marsnav_ros.motion_command:main",
            "sim = marsnav_ros.sim:main",
        ],
    },
)
