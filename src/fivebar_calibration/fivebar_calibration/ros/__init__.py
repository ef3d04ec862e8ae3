"""The calibration node and its ROS adapters of the robot and sensor ports."""
