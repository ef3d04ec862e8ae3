# The paper's experiment robot (truth = the paper's Table III "regression + lengths", as
# paper_experiment) with the errors a real small five-bar has outside the calibration model
# (fivebar_driver.sim.plant_errors; SI units). Magnitudes are typical values for links of
# 0.07 / 0.1 m and precision drives, chosen before looking at the result, not fitted to the
# paper's Table III (bench/bench_table3.py reports what comes out beside it).
description: paper Table III truth with backlash, eccentric encoders, pin play, thermal growth, sensor drift
true_home_position: [0.734212, 2.420469]                      # rad
true_link_lengths: [0.024889896, 0.069854834, 0.099864719]    # m: e, l1, l2
frame_rotation: 0.0                                           # rad
switch_offset: [0.04908738521234052, 0.04908738521234052]     # rad
unmodelled:
  # Lost motion of a precision harmonic drive (or a tensioned belt stage): catalogues give
  # <= 1 arc-min; 1 arc-min = 2.91e-4 rad total play per joint (the link lags by half of it).
  backlash: [2.909e-4, 2.909e-4]                              # rad
  # A 22-bit modular encoder disc with one read head, mounted with ~2 um eccentricity at a
  # ~20 mm track radius: once-per-revolution error 2e-6 / 0.02 = 1e-4 rad (about 20 arc-sec).
  encoder_eccentricity: [1.0e-4, 1.0e-4]                      # rad
  encoder_eccentricity_phase: [0.7, 2.1]                      # rad (arbitrary mounting)
  # Distal pin at the end point: a 6 mm pin in a reamed hole, H7/g6 fit, ~10 um diametral
  # clearance = 5 um radial play.
  pin_clearance: 5.0e-6                                       # m
  # Aluminium links (23e-6 / K) warming by 2 K as the motors run, time constant 15 min.
  thermal_expansion: 23.0e-6                                  # 1/K
  temperature_rise: 2.0                                       # K
  thermal_time_constant: 900.0                                # s
  # Interferometer drift in room air: dead path ~0.2 m x dn/dT 0.93e-6 / K x 0.5 K, plus the
  # mirror mounts' growth (~0.05 m aluminium x 23e-6 / K x 0.5 K): ~1 um over a 15-min run.
  sensor_drift: [1.0e-9, 1.0e-9]                              # m/s per beam
  # Each beam aligned to its axis of travel by eye to ~0.5 mrad (1.7 arc-min): cosine error
  # 1 - cos = 1.25e-7 (3 nm over 25 mm; the paper's collimator did better).
  beam_cosine_angle: [5.0e-4, 5.0e-4]                         # rad
