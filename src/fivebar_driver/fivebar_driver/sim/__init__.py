"""The simulation: the plant and its errors, simulated motors, drives and interferometer."""
