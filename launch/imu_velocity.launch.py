"""Driver + estimator (+ comparison) for a full ROS 2 install: `ros2 launch imu_velocity imu_velocity.launch.py`.

Declarative only. (The PyPI-only set-up this package is developed on has no `ros2 launch`;
there, `imu-velocity run --config config/imu_velocity.yaml` starts the same nodes in one process.)
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('imu_velocity'), 'config', 'imu_velocity.yaml')
    params = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 parameter file for the three nodes'),
        DeclareLaunchArgument('compare', default_value='false',
                              description='also start integration_comparison'),
        Node(package='imu_velocity', executable='imu_driver', name='imu_driver', parameters=[params]),
        Node(package='imu_velocity', executable='velocity_estimator', name='velocity_estimator',
             parameters=[params]),
        Node(package='imu_velocity', executable='integration_comparison', name='integration_comparison',
             parameters=[params], condition=IfCondition(LaunchConfiguration('compare'))),
    ])
