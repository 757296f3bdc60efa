"""ROS-free core: shapes, contact physics, camera model, estimation and planning.

Nothing in this package imports rclpy or message types; nodes and the headless runner call it.
"""
