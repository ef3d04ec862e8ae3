# slip_day_minus.yaml months later: motor 2's switch edge has moved 0.035 rad (2.0 deg) earlier
# (toward -phi), 0.015 rad before the index below home. Homing now lands one index earlier
# (-5.625 deg) on motor 2: switch-to-index 0.015 rad instead of 0.0782, d1 - d0 = -0.063 rad
# < -P/2, index_slip -1, switch_drift wrap(d1 - d0) = +0.035 rad.
description: slip_day_minus's robot after motor 2's switch drifted back across an index (-1 slip)
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m
switch_offset: [0.04908738521234052, 0.07817477042468103]     # rad, as on the calibration day
switch_drift: [0.0, -0.035]                                   # rad, + = later (toward +phi)
