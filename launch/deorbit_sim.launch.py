"""ROS 2 launch file (full ROS install): sim node + guidance node, lockstep over DDS.

    ros2 launch deorbit_guidance deorbit_sim.launch.py case:=circular-15 targets:=set3

Without a ROS install (PyPI wheels) use `deorbit sim`, which starts the same nodes itself.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("deorbit_guidance")
    sim_yaml = os.path.join(share, "config", "sim.yaml")
    guidance_yaml = os.path.join(share, "config", "guidance.yaml")
    case = LaunchConfiguration("case")
    targets = LaunchConfiguration("targets")
    sequence = LaunchConfiguration("sequence")
    plant_gravity = LaunchConfiguration("plant_gravity")
    pacing = LaunchConfiguration("pacing")
    return LaunchDescription([
        DeclareLaunchArgument("case", default_value="circular-15", description="case name"),
        DeclareLaunchArgument("targets", default_value="set3", description="set1..set5"),
        DeclareLaunchArgument("sequence", default_value="CBC", description="BC|CBC|BCB|BCBC|auto"),
        DeclareLaunchArgument("plant_gravity", default_value="kepler",
                              description="kepler|j2|j2j3j4"),
        DeclareLaunchArgument("pacing", default_value="lockstep", description="lockstep|realtime"),
        Node(
            package="deorbit_guidance",
            executable="sim_node",
            name="sim_node",
            output="screen",
            parameters=[sim_yaml, {"case": case, "plant.gravity": plant_gravity,
                                   "pacing": pacing}],
        ),
        Node(
            package="deorbit_guidance",
            executable="guidance_node",
            name="guidance_node",
            output="screen",
            parameters=[guidance_yaml, {"targets.set": targets, "guidance.sequence": sequence,
                                        "use_sim_time": True}],
        ),
    ])
