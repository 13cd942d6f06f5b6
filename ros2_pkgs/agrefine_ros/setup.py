from glob import glob

from setuptools import find_packages, setup

package_name = "agrefine_ros"
# The problem files live in the repository's config/ (the source of truth, shared with the
# core's CLI and the tests); this package installs them into share/agrefine_ros/config/, so
# the launch file's default $(find-pkg-share agrefine_ros)/config/building8.yaml exists in
# an install. (Building this package needs the repository around it; its install does not.)
problems = sorted(glob("../../config/*.yaml"))
problems = [p for p in problems if not p.endswith(".launch.yaml")]

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The Fast DDS profile is loaded by path (FASTRTPS_DEFAULT_PROFILES_FILE).
    package_data={package_name: ["fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
        ("share/" + package_name + "/launch", ["launch/building8.launch.yaml", "launch/robots3.launch.yaml",
                                               "launch/building8.foxglove.json", "launch/robots3.foxglove.json"]),
        ("share/" + package_name + "/config", problems),
    ],
    install_requires=["agrefine", "agrefine_sim", "numpy", "PyYAML", "rosbags"],
    zip_safe=False,
    description="ROS 2 nodes, launcher and topic tool for agrefine",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "subsystem_node = agrefine_ros.subsystem_node:main",
            "coordinator_node = agrefine_ros.coordinator_node:main",
            "recorder_node = agrefine_ros.recorder_node:main",
            "simulator_node = agrefine_ros.simulator_node:main",
        ],
        # Sub-commands of the core `agrefine` CLI (agrefine.cli dispatches this group).
        "agrefine.commands": [
            "launch = agrefine_ros.launcher.cli:launch_main",
            "topic = agrefine_ros.topic_tool:topic_main",
            "service = agrefine_ros.service_tool:service_main",
            "node = agrefine_ros.cli:node_main",
            "demo = agrefine_ros.demo:demo_main",
            "testbed = agrefine_ros.testbed.cli:testbed_main",
            "bag = agrefine_ros.bag_tool:bag_main",
        ],
    },
)
