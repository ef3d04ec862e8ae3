"""The sweep: its plan, the averaging of readings and the measured sweep record."""
