# A robot built exactly as designed: calibration should find the nominal values.
description: true robot = nominal design
true_home_position: [0.7853981633974483, 2.356194490192345]   # rad: 45 deg, 135 deg
true_link_lengths: [0.025, 0.070, 0.100]                      # m
frame_rotation: 0.0                                           # rad
