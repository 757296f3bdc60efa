"""Headless experiments: the rig, the camera model and the estimator in lockstep, no ROS."""
