# The best static network of fixed sensors against the moving formations of Problem 1.
# optsample run static_vs_moving [--quick]
# The sections plume ... sweep and horizon are greedy_vs_horizon's (declared once in
# optsample/experiments/problem1.py and greedy_vs_horizon.py); this study's own keys (seeds,
# horizons, the static design) are declared in optsample/experiments/static_vs_moving.py. Set here:
# only what differs from those defaults, each with its reason: greedy_vs_horizon's mission, so the
# moving strategies are that study's, with the same samples per run.
kind: static_vs_moving           # the experiment module optsample.experiments.static_vs_moving

mission:
  steps: 200                     # as greedy_vs_horizon: the 1000 s mission in steps of 5 s; 200 samples per agent and per fixed sensor
  Ts: 5.0                        # as greedy_vs_horizon: one plan per 5 m, so N = 5 looks 25 m ahead
  substeps: 25                   # as greedy_vs_horizon: keeps Problem 1's control period Ts/25 = 0.2 s

fit:
  every: 2                       # as greedy_vs_horizon: keeps Problem 1's fit every 10 s
  trust:
    rule: relative-std         # as problem1_table72: its figures were measured with the late hand-over (docs/robust.md)
  global_start:
    t0_min: 0.0                # the ED network's release-time prior, as the README's table was made: 0-60 s
    t0_max: 60.0               # (the schema derives the window from the mission when these are null)
