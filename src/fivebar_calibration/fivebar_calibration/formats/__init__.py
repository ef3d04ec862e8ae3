"""The formats of a sweep and a run: CSV, rosbag2, and the recorder seam."""
