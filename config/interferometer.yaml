# interferometer parameters (--params-file format), SI units. noise_sigma is the paper's
# simulation sigma, 0.01 mm per axis (docs/paper.md, paper IV.A).
/**:
  ros__parameters:
    mode: displacement              # displacement | absolute
    noise_sigma: [1.0e-5, 1.0e-5]   # m, per axis (x, y)
    resolution: 1.0e-9              # m
    beam_misalignment: 0.0          # rad, added to the sim_profile's frame_rotation
    rate: 100.0                     # Hz
    diagnostics_period: 1.0         # s, /diagnostics (and on every change); read only
    zero_timeout: 4.0               # s, ~/zero waits this long for a position; read only
    beam_interrupted: false         # fault injection
    seed: -1                        # -1 = fresh entropy
    sim_profile: ''                 # give the driver's profile to see its frame_rotation
