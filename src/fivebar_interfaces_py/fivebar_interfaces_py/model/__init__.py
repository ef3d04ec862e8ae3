"""The robot model: five-bar kinematics and the measurement equation."""
