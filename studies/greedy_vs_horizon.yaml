# Greedy D-optimal ascent (6.5)-(6.6) against receding-horizon D-optimal plans, on Problem 1.
# optsample run greedy_vs_horizon [--quick]   (issue 6)
kind: greedy_vs_horizon
name: greedy_vs_horizon
seed: 0                          # base of every run's noise seed (study seed, run seed, start)

plume:
  normalisation: thesis          # (3.7) as printed: Table 7.1's C0 = 5e6 only makes sense with it
  truth: {Dxx: 0.07, Dyy: 0.07, Dxy: -0.01, C0: 5.0e+6, x0: 80.0, y0: 80.0, t0: 30.0}   # Table 7.1
  prior: {Dxx: 0.084, Dyy: 0.084, Dxy: -0.012, C0: 6.0e+6, x0: 1.0, y0: 1.0, t0: 36.0}  # Table 7.1 a-priori
  wind: [0.0, 0.0]               # the thesis gives no wind for Problem 1: pure diffusion

region:
  x: [0.0, 160.0]                # the thesis's figures span about 0-160 m
  y: [0.0, 160.0]

starts: [[20.0, 20.0], [120.0, 20.0], [20.0, 120.0]]   # Table 7.2's three starts
seeds: 20                        # noise seeds per start (issue 6: >= 20 x 3 starts)

measurement:
  noise_std: 1.0e-3              # not in the thesis; small enough that the plume (peak ~50 at
                                 # 1000 s after release) is seen ~45 m from its centre

mission:
  Ts: 5.0                        # sampling time, s; not in the thesis; 5 m per step at 1 m/s
  steps: 200                     # 1000 s of sampling: search, then >= 100 planned steps
  t_start: 1000.0                # first sample 970 s after the release: plume radius ~17 m
  heading: 0.0                   # the formation keeps its orientation (the mission's convention)

formation:
  shape: square                  # 4 agents (issue 6's benchmark size); Fig. 4.1 leaves it open
  size: 10.0                     # side, m: about half the plume's 1/e radius at t_start

controller:                      # gains of (4.1)/(4.8)/(5.6); not in the thesis
  gamma: 1.0                     # consensus gain, 1/s
  alpha: 0.5                     # tracking gain, 1/s
  k: 0.2                         # coupling gain, 1/s
  d: 0.5                         # sensor offset ahead of the wheel axis, m (must be > 0)
  v_max: 3.0                     # agents' limits, above the centre's so the formation can follow
  omega_max: 3.0

fit:
  every: 5                       # estimator period p (6.1), in samples per agent
  min_samples: 20                # > 7 parameters, a few steps of 4 agents
  trust_rel_std: 0.1             # trusted once every CRLB std < 10 % of its scale
  method: gauss-newton           # (6.1) by trust-region Gauss-Newton
  max_iter: 200                  # from a global start it needs ~50-60 iterations
  global_start:                  # the source can be anywhere in the region (THESIS_NOTES.md)
    n_xy: 21
    n_t0: 7
    refine: 2
    t0_range: [0.0, 900.0]       # released before sampling started

search:                          # shared by every strategy until the source is located
  speed: 1.0                     # m/s, the centre's speed limit below
  lane_spacing_m: 30.0           # lawnmower lanes; the plume is seen ~45 m away
  margin_m: 8.0                  # lanes keep the formation this far inside the region
  switch_std_m: 2.0              # located: CRLB std of x0 and y0 below 2 m

greedy:
  epsilon: 50.0                  # gain of (6.6); large so that (6.6) mostly saturates at v_sat
  v_sat: 1.0                     # saturation speed (6.6), m/s, equal to the horizon's v_max
  ridge: 1.0e-6                  # added to the scaled FIM, as the horizon's regularisation

horizon:
  v_max: 1.0                     # centre speed limit, m/s, equal to greedy's v_sat (fair)
  omega_max: 0.2                 # centre turn rate, rad/s: a 5 m turning radius at 1 m/s
  effort_weight: 1.0e-3          # rho: breaks ties where the information is flat
  regularisation: 1.0e-6         # delta added to the scaled FIM, as greedy's ridge
  solver: ipopt                  # sqpmethod+qrqp is the C-exportable option (see the bench)
  max_iter: 100
  margin_m: 1.0                  # clearance of the formation from the region's edge
  accel_max: null                # no acceleration limits (the agents' controller has none)
  omega_accel_max: null

horizons: [5, 10, 20]            # issue 6
tolerance_rel: 0.05              # "time until every parameter is within 5 % of the truth"
figures: true
