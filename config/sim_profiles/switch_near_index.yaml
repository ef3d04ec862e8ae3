# Home switch of motor 1 only 0.002 rad (0.11 deg) before its home index, inside the default
# index_margin (0.01 rad): homing is flagged as an index-slip risk (refused by default) and,
# with home_switch_sigma 0.001 rad, lands one index late now and then.
description: paper simulation truth with motor 1's switch next to an index pulse
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad
true_link_lengths: [0.02497, 0.07003, 0.09997]                # m
switch_offset: [0.002, 0.04908738521234052]                   # rad
