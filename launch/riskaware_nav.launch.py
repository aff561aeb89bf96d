"""Launch the risk-aware navigation graph on a ROS 2 Jazzy install.

ros2 launch riskaware_nav riskaware_nav.launch.py [params_file:=...] [evaluate:=true bag:=...]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """Segmentation and planner nodes, and optionally the evaluator replaying a bag."""
    config = PathJoinSubstitution([FindPackageShare('riskaware_nav'), 'config'])
    params_file = LaunchConfiguration('params_file')
    evaluate = LaunchConfiguration('evaluate')
    bag = LaunchConfiguration('bag')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file',
                default_value=PathJoinSubstitution([config, 'riskaware_nav.yaml']),
                description='ROS 2 parameters file for all three nodes',
            ),
            DeclareLaunchArgument(
                'evaluate', default_value='false', description='also run evaluator_node'
            ),
            DeclareLaunchArgument(
                'bag', default_value='', description='bag the evaluator replays'
            ),
            Node(
                package='riskaware_nav',
                executable='segmentation_node',
                parameters=[params_file],
                output='screen',
            ),
            Node(
                package='riskaware_nav',
                executable='planner_node',
                parameters=[params_file],
                output='screen',
            ),
            Node(
                package='riskaware_nav',
                executable='evaluator_node',
                parameters=[params_file, {'bag': bag}],
                condition=IfCondition(evaluate),
                output='screen',
            ),
        ]
    )
