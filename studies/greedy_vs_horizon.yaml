# Greedy D-optimal ascent (6.5)-(6.6) against receding-horizon D-optimal plans on Problem 1.
# optsample run greedy_vs_horizon [--quick]
# The sections plume ... sweep are Problem 1's, with the same keys, meaning and defaults (declared
# once in optsample/experiments/problem1.py); this study's own keys are declared in
# optsample/experiments/greedy_vs_horizon.py. Set here: only what differs from those defaults, each
# with its reason (a coarser sampling step, so that a horizon of N steps spans the plume's scale,
# and the same mission duration, control period and fit period in seconds as Problem 1).
kind: greedy_vs_horizon          # the experiment module optsample.experiments.greedy_vs_horizon

mission:
  steps: 200                     # Problem 1: 1000 x 1 s; here the same 1000 s mission in steps of 5 s
  Ts: 5.0                        # Problem 1: 1 s; one plan per 5 m, so N = 5..20 looks 25-100 m ahead, the plume's scale
  substeps: 25                   # Problem 1: 5; keeps Problem 1's control period Ts/25 = 0.2 s

fit:
  every: 2                       # Problem 1: 10; keeps Problem 1's fit every 10 s
  trust:
    rule: relative-std         # as problem1_table72: its figures were measured with the late hand-over (docs/robust.md)
