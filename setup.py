"""ament_python build of demo_planner_ros (colcon in a ROS workspace, or `pip install -e .`)."""

import os

from setuptools import find_packages, setup

PACKAGE = "demo_planner_ros"
HERE = os.path.dirname(os.path.abspath(__file__))


def share_tree(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing folder/ (recursively) under share/<package>/folder/."""
    entries = []
    for root, _dirs, files in os.walk(os.path.join(HERE, folder)):
        rel_root = os.path.relpath(root, HERE)
        paths = sorted(os.path.join(rel_root, name) for name in files if not name.startswith("."))
        if paths:
            entries.append((os.path.join("share", PACKAGE, rel_root), paths))
    return sorted(entries)


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    # Robot and object model files are read from the package folder at run time.
    package_data={"demo_planner_ros.scene.robot_models": ["*.urdf", "*.srdf"],
                  "demo_planner_ros.scene.object_models": ["*.obj", "LICENSE"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [os.path.join("resource", PACKAGE)]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
        *share_tree("config"),
        *share_tree("bags"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="demo_planner_ros developers",
    maintainer_email="dev@example.com",
    description="Plan robot manipulation by following a human demonstration (ROS 2 Jazzy).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "demo-planner = demo_planner_ros.cli:main",
            "planner_node = demo_planner_ros.ros.planner_node:main",
            "bag_play = demo_planner_ros.ros.bag_play:main",
            "plan_client = demo_planner_ros.ros.plan_client:main",
            "benchmark_node = demo_planner_ros.ros.benchmark_node:main",
        ],
    },
)
