# Calibration day of the other index-slip pair: motor 2's home switch 0.02 rad after
# the index below its home index (switch_offset P - 0.02 rad, P = 2 pi / 64), outside the default
# index_margin. Its later twin slip_minus_one.yaml: the same robot after that switch moved back.
description: calibration day, motor 2's switch 0.02 rad after the index below its home index
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad: 40 deg, 140 deg
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m: e, l1, l2
switch_offset: [0.04908738521234052, 0.07817477042468103]     # rad
