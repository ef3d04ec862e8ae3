# Calibration day of an index-slip pair. The paper simulation's robot with motor 1's
# home switch 0.02 rad (1.15 deg) before its home index: outside the default index_margin
# (0.01 rad), so homing repeats (home_switch_sigma 0.001 rad is 20 sigma away from the index).
# Its later twin slip_plus_one.yaml is the same robot after that switch moved 0.035 rad.
description: calibration day, motor 1's switch 0.02 rad before its home index
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad: 40 deg, 140 deg
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m: e, l1, l2
switch_offset: [0.02, 0.04908738521234052]                    # rad
