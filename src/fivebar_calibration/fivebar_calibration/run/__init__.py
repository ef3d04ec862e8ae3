"""A calibration run: its procedure, states, progress record, adoption and results."""
