"""The driver and interferometer nodes (ROS wiring only)."""
