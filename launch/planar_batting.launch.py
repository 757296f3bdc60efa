"""ros2 launch file for a real ROS 2 install (colcon workspace): the node graph on sim time.

    ros2 launch planar_batting_ros planar_batting.launch.py

On the PyPI-wheels path (no ``ros2 launch``), ``make run`` / ``python -m planar_batting_ros.run``
brings the same executables up instead.
"""

from launch_ros.actions import Node

from launch import LaunchDescription

NODES = ['world_sim', 'camera', 'estimator']


def generate_launch_description():
    return LaunchDescription([
        Node(package='planar_batting_ros', executable=name, name=name, output='screen',
             parameters=[{'use_sim_time': True}])
        for name in NODES
    ])
