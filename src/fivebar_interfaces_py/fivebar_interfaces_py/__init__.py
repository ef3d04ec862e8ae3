"""fivebar wire contract (names, QoS, conversions) and the shared five-bar robot model.

``names`` and ``kinematics`` import no rclpy; ``qos`` and ``conversions`` need it.
"""
