"""fivebar_driver: the five-bar rig's driver and position sensor, with their simulation.

Pure cores (no rclpy): ``motor``, ``trajectory``, ``controller``, ``profiles``, ``params``, the
interferometer ``interferometer_model``. Hardware seams: ``backend.MotorBackend`` (motors) and
``sensor.SensorBackend`` (interferometer or tracker); the simulation implements both
(``sim_motors``, ``interferometer_model.SimulatedInterferometer``) and ``hardware`` picks one by
the ``backend`` parameter. CANopen CiA 402 drives: ``cia402`` (the backend), ``cia402_protocol``
(the profile's rules, pure) and ``sim_cia402`` (simulated drives on a virtual CAN bus). Thin
nodes: ``driver_node``, ``interferometer_node`` (shared main and stop in ``node_common``).
"""
