"""planar_batting_ros: planar batting under shape, pose and impact uncertainty, on ROS 2."""
