"""The command-line tools: calibrate, identify, study."""
