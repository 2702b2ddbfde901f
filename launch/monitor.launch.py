"""
Launch the rotor_monitor suite for one test cell (``ros2 launch rotor_monitor monitor.launch.py``).

Arguments: ``config`` rig YAML, ``namespace`` of the test cell (e.g.
``cell3``), ``use_sim_time`` for bag replays, ``model_params`` /
``comparator_params`` parameter files (default: the shipped config/ files).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return model_node + comparator_node under one namespace."""
    share = get_package_share_directory('rotor_monitor')
    config = LaunchConfiguration('config')
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=os.path.join(
            share, 'config', 'example_rig.yaml'), description='rig config YAML'),
        DeclareLaunchArgument('namespace', default_value='', description='test-cell namespace'),
        DeclareLaunchArgument('use_sim_time', default_value='false'),
        DeclareLaunchArgument('model_params', default_value=os.path.join(
            share, 'config', 'model_node.yaml')),
        DeclareLaunchArgument('comparator_params', default_value=os.path.join(
            share, 'config', 'comparator_node.yaml')),
        Node(package='rotor_monitor', executable='model_node', namespace=namespace,
             parameters=[LaunchConfiguration('model_params'),
                         {'config': config, 'use_sim_time': use_sim_time}]),
        Node(package='rotor_monitor', executable='comparator_node', namespace=namespace,
             parameters=[LaunchConfiguration('comparator_params'),
                         {'use_sim_time': use_sim_time}]),
    ])
