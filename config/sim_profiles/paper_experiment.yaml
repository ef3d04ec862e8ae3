# The paper's experiment as a simulation: truth = the paper's Table III "regression + lengths".
description: paper Table III regression + lengths as the true robot
true_home_position: [0.734212, 2.420469]                      # rad
true_link_lengths: [0.024889896, 0.069854834, 0.099864719]    # m: e, l1, l2
frame_rotation: 0.0                                           # rad
switch_offset: [0.04908738521234052, 0.04908738521234052]     # rad
