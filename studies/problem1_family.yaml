# Problem 1 on plumes nobody tuned for: 30 plumes drawn from a stated family at two noise levels,
# the same strategy settings for all (the defaults of the problem1 sections, unchanged).
# optsample run problem1_family [--quick]
kind: problem1_family
seed: 0                          # base of the plume draws and of every run's noise seed

family:
  n_plumes: 30                   # >= 30 plumes per noise level, so a share of 95 % is 1-2 missions
  Dxx: [0.03, 0.15]              # m^2/s, around Table 7.1's 0.07 by a factor 2 either way
  Dyy: [0.03, 0.15]              # m^2/s, as Dxx
  Dxy_rel_max: 0.3               # |Dxy| <= 0.3 sqrt(Dxx Dyy): anisotropic, well inside positive definite
  C0: [1.0e+6, 1.0e+7]           # log-uniform around Table 7.1's 5e6
  source_min_distance_m: 40.0    # the source is never next to a start: the sweep must find it
  t0_after_start: [0.0, 60.0]    # release 0-60 s after sampling starts (Table 7.1: 30 s)
  wind_max: 0.01                 # m/s, known: a light draught, 10 m over a 1000 s mission
  prior_rel_offset: 0.2          # Table 7.1's prior is 20 % off in D and C0
  prior_source: [1.0, 1.0]       # Table 7.1's prior source: the region's corner

noise_levels: [0.1, 1.0]         # problem1_table72's noise and ten times it

strategies: [greedy, robust-greedy, horizon, robust-horizon, lawnmower]   # the lawnmower alone is the baseline
