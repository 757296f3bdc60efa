"""ros2 launch file for a real ROS 2 install (colcon workspace): the node graph on sim time.

    ros2 launch planar_batting_ros planar_batting.launch.py

world_sim is the clock (it publishes /clock and runs on wall time); every other node follows
sim time. On the PyPI-wheels path (no ``ros2 launch``), ``make run`` /
``python -m planar_batting_ros.run`` brings the same executables up instead. On hardware, drop
world_sim and camera and start the arm and camera drivers in their place (README).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription

CONFIG = os.path.join(get_package_share_directory('planar_batting_ros'), 'config')


def generate_launch_description():
    on_sim_time = {'use_sim_time': True}
    return LaunchDescription([
        Node(package='planar_batting_ros', executable='world_sim', name='world_sim',
             output='screen'),
        Node(package='planar_batting_ros', executable='camera', name='camera',
             output='screen', parameters=[on_sim_time]),
        Node(package='planar_batting_ros', executable='estimator', name='estimator',
             output='screen',
             parameters=[os.path.join(CONFIG, 'estimator.yaml'), on_sim_time]),
    ])
