# fivebar_driver parameters (--params-file format): the paper's nominal values (docs/paper.md), SI.
# `/**` applies them whatever the node's name or namespace (-r __ns:=/robot1, -r __node:=...).
/**:
  ros__parameters:
    home_position: [0.7853981633974483, 2.356194490192345]       # rad: 45 deg, 135 deg
    link_lengths: [0.025, 0.070, 0.100]                         # m: e, l1, l2
    # link_lengths_extended: [e, l11, l12, l21, l22]          # m; unset = use link_lengths
    nominal_home_position: [0.7853981633974483, 2.356194490192345]  # rad (read only)
    nominal_link_lengths: [0.025, 0.070, 0.100]                 # m (read only)
    home_position_bound: 0.2                                    # rad (read only)
    link_length_bound: 0.002                                    # m (read only)
    calibration_file: ''                                        # a calibration.yaml, checked whole at start
    publish_rate: 100.0                                         # Hz
    time_scale: 1.0                                             # simulated s per wall s
    max_velocity: 2.0                                           # rad/s
    max_acceleration: 20.0                                      # rad/s^2
    homing_velocity: 0.5                                        # rad/s
    joint_lower_limits: [-0.5, 1.1415926535897931]              # rad
    joint_upper_limits: [2.0, 3.641592653589793]                # rad
    singularity_margin: 0.1                                     # |sin| of link angles
    counts_per_revolution: 4194304                              # 2^22
    index_pulses_per_revolution: 64
    home_switch_sigma: 0.001                                    # rad
    index_margin: 0.01                                          # rad
    refuse_index_risk: true
    # the calibration the driver runs on (the calibration node writes these with the geometry
    # in one atomic set; a calibration_file holds them too)
    robot_id: ''                                                # read only; '' = no check of the file's robot
    index_slip_policy: correct                                  # correct | refuse
    calibration_id: ''                                          # '' none | manual | the id
    calibration_date: ''                                        # ISO 8601 UTC
    calibration_robot_id: ''                                    # the robot the calibration was made on
    # calibration_switch_to_index: [d0_1, d0_2]                 # rad; unset = no record, no slip check
    # calibrated_region: [x_min, x_max, y_min, y_max]           # m, corrected_pose's frame; unset = unknown
    calibration_lease: 0.0                                      # s; 0 = a write is permanent
    sim_profile: paper_simulation                               # name or YAML path
    sim_seed: -1                                                # -1 = fresh entropy
