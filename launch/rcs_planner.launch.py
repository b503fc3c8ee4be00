"""Start rcs_planner_node with the installed parameters, and optionally the fake obstacle publisher.

    ros2 launch rcs_planner rcs_planner.launch.py [params_file:=FILE] [fake_obstacles:=true]
                                                  [scenario:=multi_n3.yaml] [use_sim_time:=false]
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "rcs_planner"


def generate_launch_description() -> LaunchDescription:
    """The node, its parameters file and the optional fake obstacle publisher."""
    share = Path(get_package_share_directory(PACKAGE))
    params = LaunchConfiguration("params_file")
    sim_time = LaunchConfiguration("use_sim_time")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=str(share / "config" / "rcs_planner.yaml"),
                              description="parameters of rcs_planner_node"),
        DeclareLaunchArgument("fake_obstacles", default_value="false",
                              description="also start fake_obstacle_publisher (a scenario as a tracker)"),
        DeclareLaunchArgument("scenario", default_value="multi_n3.yaml",
                              description="scenario of the fake obstacle publisher"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="use /clock"),
        Node(package=PACKAGE, executable="rcs_planner_node", name="rcs_planner", output="screen",
             parameters=[params, {"use_sim_time": sim_time}]),
        Node(package=PACKAGE, executable="fake_obstacle_publisher", name="fake_obstacle_publisher",
             output="screen", condition=IfCondition(LaunchConfiguration("fake_obstacles")),
             parameters=[params, {"scenario": LaunchConfiguration("scenario"), "use_sim_time": sim_time}]),
    ])
