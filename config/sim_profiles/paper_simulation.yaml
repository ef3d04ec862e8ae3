# The paper's simulation (IV.A): true home 40 deg / 140 deg, dL = (-0.03, +0.03, -0.03) mm.
description: paper IV.A simulation truth
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad: 40 deg, 140 deg
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m: e, l1, l2
frame_rotation: 0.0                                           # rad
switch_offset: [0.04908738521234052, 0.04908738521234052]     # rad: half an index spacing
