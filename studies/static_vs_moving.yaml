# The best static network of fixed sensors against the moving formations of Problem 1.
# optsample run static_vs_moving [--quick]
# Every section of greedy_vs_horizon (studies/greedy_vs_horizon.yaml: plume, region, starts,
# measurement, mission, formation, controller, fit, greedy, sweep, horizon) keeps that study's value:
# the moving strategies are that study's, with the same samples per run. This file sets what differs.
kind: static_vs_moving
name: static_vs_moving
seed: 0                          # run k uses seed + k; Problem 1's noise stream per (seed, start)
seeds: 2                         # noise seeds (x 3 starts for the moving runs): keeps the study to about 5 minutes
horizons: [5]                    # one receding horizon: greedy_vs_horizon found N = 5..20 within 0.7 in log det

# greedy_vs_horizon's values where it differs from Problem 1 (the same 1000 s mission in steps of 5 s)
mission:
  steps: 200                     # 200 samples per agent (and per fixed sensor)
  Ts: 5.0                        # one plan per 5 m, so N = 5 looks 25 m ahead
  substeps: 25                   # keeps Problem 1's control period Ts/25 = 0.2 s
fit:
  every: 2                       # keeps Problem 1's fit every 10 s

static:                          # optsample.design.exact_design on fixed sensors (one per agent)
  grid: 21                       # candidate positions per axis: 7 m apart inside the margin
  margin: 10.0                   # candidates stay 10 m inside the region, as the sweep's lanes
  ed_samples: 16                 # parameter samples of the ED network (source uniform in the region, t0 in the fit's range)
  criterion: D                   # log det of the FIM (6.4), the moving planners' criterion
  networks: [static-prior, static-ed, static-truth]   # static-truth is a bound: it is placed with the truth
logs: true                       # the first seed's moving mission logs (.npz), for optsample animate
