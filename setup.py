from glob import glob

from setuptools import find_packages, setup

package_name = "rcs_planner"

setup(
    name=package_name,
    version="0.1.0",
    description=(
        "Open-loop path planning among moving obstacles with uncertain speeds, "
        "using a relevant constraint sensitivity (RCS) penalty"
    ),
    license="Apache-2.0",
    maintainer="rcs_planner maintainers",
    maintainer_email="maintainers@example.com",
    python_requires=">=3.10",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml")) + sorted(glob("config/*.rviz"))),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
        ("share/" + package_name + "/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
    ],
    # The ROS client library and message packages are not listed here: on a robot they come
    # from the ROS installation (package.xml), in the development venv from requirements.txt.
    install_requires=["numpy", "casadi", "pyyaml"],
    extras_require={
        "test": ["pytest", "ruff", "scipy", "colcon-core", "colcon-ros", "colcon-python-setup-py"],
        "plots": ["matplotlib"],
    },
    entry_points={
        "console_scripts": [
            "rcs-plan = rcs_planner.tools.cli:main",
            "rcs-experiments = rcs_planner.tools.experiments:main",
            "rcs-bench = rcs_planner.tools.bench:main",
            "rcs_planner_node = rcs_planner.ros.node:main",
            "fake_obstacle_publisher = rcs_planner.ros.fake_obstacles:main",
        ],
    },
)
