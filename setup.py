"""ament_python package geo_dmp_ros (also installable with pip into a venv)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "geo_dmp_ros"

# Nodes: one console script each, so `ros2 run geo_dmp_ros <name>` works after a colcon build.
NODES = [
    "sim_bridge",
    "impedance_controller",
    "dmp_stepper",
    "trajectory_generator",
    "surface_encoder",
    "demo_recorder",
    "bag_player",
    "demonstrator",
    "grind_sequencer",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["robot/urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + PACKAGE + "/config/profiles", glob("config/profiles/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "pin>=3.0",
        "mujoco==4.0.1",
        "rosbags>=0.10",
        "mcap>=1.2",
        "zstandard>=0.21",  # MCAP chunk compression (io/mcap_writer.py)
        "lz4>=4",
        "mcap-ros2-support>=0.5",
        "matplotlib>=3.7",
        "PyYAML>=6",
        "imageio>=2.31",
        "imageio-ffmpeg>=0.4.9",
    ],
    extras_require={
        # On a full ROS 2 Jazzy install rclpy and the messages come from ROS: leave this out.
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "test": [
            "pytest>=7",
            "ruff",
            "movement-primitives==0.9.1",
            "pytransform3d>=3.6",
            "colcon-common-extensions",
            "colcon-ros",
            "ros-jazzy-ament-package",
        ],
    },
    zip_safe=True,
    maintainer="geo_dmp_ros developers",
    maintainer_email="dev@geo-dmp-ros.invalid",
    description="Robotic grinding skills with arc-length and geodesic-length DMPs on ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{n} = {PACKAGE}.nodes.{n}:main" for n in NODES]
        + ["geo-dmp = geo_dmp_ros.cli.main:console_main"],
    },
)
