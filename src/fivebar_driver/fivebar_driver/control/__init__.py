"""The robot controller: motors, homing, trajectories, the calibration it runs on."""
