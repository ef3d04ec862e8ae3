"""fivebar calibration: sweep recording, home/link-length identification, Monte Carlo study.

The science core imports no rclpy and works on recorded data without a robot:

* ``sweep_csv``: the sweep CSV of docs/CONTRACT.md (``Sweep``, ``SweepWriter``, ``read_sweep``);
* ``identification``: the paper's iterative method and nonlinear regression, statistics,
  identifiability, validation and pose selection, behind one facade ``identify(sweep, ...)``;
* ``study``: the Monte Carlo study of the paper's simulation conditions;
* ``identify_cli`` / ``study_cli``: the offline command-line tools.

The ROS node (``calibration_node``) wires these to the driver and the interferometer.
"""
