# A switch creeping during a run (homing repeatability): motor 1's edge starts 0.035 rad before
# its home index and moves 0.005 rad later on every homing (homings counted from 1: the k-th at
# -0.035 + 0.005 (k - 1)). The 1st to 7th homings zero on the same index (switch-to-index 0.035
# down to 0.005 rad); the 6th to 10th come within the default index_margin (0.01 rad:
# index_risk, refused unless refuse_index_risk false); from the 8th homing on (edge at or past
# the index) homing lands one index later: +5.625 deg on motor 1, about 7 mm at the end point.
# Against a record taken at the 1st homing the slip is seen up to the 10th; at the 11th the
# drift (0.05 rad) exceeds P/2 and reads as a smaller drift the other way. Motor 2 repeats
# (switch at mid-period, no creep).
description: motor 1's switch creeps 0.005 rad per homing and crosses its home index at homing 7
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m
switch_offset: [0.035, 0.04908738521234052]                   # rad
switch_drift_per_homing: [0.005, 0.0]                         # rad per homing
