"""fivebar_driver: the simulated five-bar rig (motors, encoders, homing) and its interferometer.

Pure cores (no rclpy): ``motor``, ``trajectory``, ``backend``, ``controller``, ``profiles``,
``interferometer_model``, ``params``. Thin nodes: ``driver_node``, ``interferometer_node``.
"""
