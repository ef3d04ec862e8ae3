"""The two ports a run talks to the rig through (robot, sensor) and the wire rules."""
