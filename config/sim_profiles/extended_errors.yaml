# Errors outside the paper's model: four links of different lengths (about +-0.05 mm each) and
# an interferometer frame rotated by 2e-4 rad (41 arc seconds). The interferometer sees the
# rotation when it is given this profile too (sim_profile: extended_errors).
description: paper simulation home, one length per link, rotated interferometer frame
true_home_position: [0.6981317007977318, 2.443460952792061]   # rad: 40 deg, 140 deg
true_link_lengths_extended: [0.02497, 0.07005, 0.06996, 0.09995, 0.10004]  # m: e, l11, l12, l21, l22
frame_rotation: 2.0e-4                                        # rad
