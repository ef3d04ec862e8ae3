# slip_day.yaml months later: motor 1's switch edge has moved 0.035 rad (2.0 deg) later in the
# homing direction, past its home index (0.015 rad past it: outside index_margin). Homing now
# lands one index later (+5.625 deg) on motor 1: switch-to-index 0.0832 rad instead of 0.02,
# d1 - d0 = +0.063 rad > P/2, index_slip +1, switch_drift wrap(d1 - d0) = -0.035 rad.
description: slip_day's robot after motor 1's switch drifted across its home index (+1 slip)
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m
switch_offset: [0.02, 0.04908738521234052]                    # rad, as on the calibration day
switch_drift: [0.035, 0.0]                                    # rad, + = later (toward +phi)
