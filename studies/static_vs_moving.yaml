# The best static network of fixed sensors against the moving formations of Problem 1.
# optsample run static_vs_moving [--quick]
# Every section from plume to horizon is greedy_vs_horizon's (studies/greedy_vs_horizon.yaml), with
# the same keys and values: the moving strategies are that study's, with the same samples per run.
kind: static_vs_moving
name: static_vs_moving
seed: 0                          # run k uses seed + k; Problem 1's noise stream per (seed, start)
seeds: 2                         # noise seeds (x 3 starts for the moving runs): keeps the study to about 5 minutes

plume:
  model: advection-diffusion-2d  # the thesis's model (3.7); the truth has the same form (inverse crime, Sec. 7.1)
  normalisation: thesis          # (3.7) as printed: Table 7.1's C0 = 5e6 only makes sense with it
  truth: {Dxx: 0.07, Dyy: 0.07, Dxy: -0.01, C0: 5.0e+6, x0: 80.0, y0: 80.0, t0: 30.0}   # Table 7.1 true values
  prior: {Dxx: 0.084, Dyy: 0.084, Dxy: -0.012, C0: 6.0e+6, x0: 1.0, y0: 1.0, t0: 36.0}  # Table 7.1 a-priori values
  wind: [0.0, 0.0]               # the thesis gives no wind for Problem 1: pure diffusion, known to be zero

region: {x_min: 0.0, y_min: 0.0, x_max: 160.0, y_max: 160.0}   # the thesis's figures span about 0-160 m

starts: [[20.0, 20.0], [120.0, 20.0], [20.0, 120.0]]   # Table 7.2's three starts (virtual centre, m)

measurement:
  noise_std: 0.1                 # not in the thesis; 0.1 kg/m^3 is 0.2-1 % of the plume's peak over the mission

mission:
  steps: 200                     # DIFFERS from Problem 1 (1000 x 1 s): the same 1000 s mission in steps of 5 s
  Ts: 5.0                        # DIFFERS (1 s): one plan per 5 m, so N = 5..20 looks 25-100 m ahead, the plume's scale
  t_start: 0.0                   # sampling starts at t = 0, 30 s before the release (Table 7.1's t0 = 30 s)
  substeps: 25                   # DIFFERS (5): keeps Problem 1's control period Ts/25 = 0.2 s
  heading: 0.0                   # the formation keeps its orientation (no re-arranging when the gradient turns)

formation:
  shape: square                  # Fig. 4.1 sketches options; 4 agents on a square is the simplest 2-D control volume
  size: 6.0                      # side, m: a fraction of the plume's 1/e radius (~10-17 m over the mission)
  n_agents: 4                    # used by polygon/line shapes only; the square has 4
  graph: ring                    # directed ring with agent 0 the leader: a spanning tree, each agent hears one other

controller:
  gamma: 1.0                     # (4.1) consensus gain, 1/s: estimates converge in ~1 s
  alpha: 1.0                     # (4.8) tracking gain, 1/s
  k: 0.5                         # (4.8) coupling gain, 1/s: formation errors shared, half the tracking gain
  d: 0.5                         # (5.2) sensor offset ahead of the axle, m: keeps omega = u/d moderate
  v_max: 2.0                     # unicycle speed limit, m/s: twice the centre's speed, headroom for corrections
  omega_max: 3.0                 # turn-rate limit, rad/s

fit:
  every: 2                       # DIFFERS (10): keeps Problem 1's fit every 10 s
  method: gauss-newton           # trust-region Gauss-Newton with the exact Jacobian (the thesis suggests LM; same family)
  min_samples: 8                 # more samples than the 7 parameters
  detect_sigma: 5.0              # no fit until a sample exceeds 5 noise stds: before that the data are noise
  trust_rel_std: 0.1             # trusted once every CRLB std < 10 % of the parameter's scale: then warm starts only
  global_every: 5                # while untrusted, a global start at the first fit after detection and every 5th fit
  global:
    n_xy: 11                     # coarse grid over the region (16 m spacing), refined 3 times: ~2 s per search
    n_t0: 4                      # release-time grid points
    refine: 3                    # refinement rounds of the search
    t0_min: 0.0                  # the release happened after sampling started (t_start) ...
    t0_max: 60.0                 # ... and within 60 s of it (the search also cuts t0 at the first detection)

greedy:
  epsilon: 1.0                   # gain of (6.6), m/s per unit of dJ/dchi (1/m); |grad J| ~ 1/m near the plume, so ~ v_sat
  v_sat: 1.0                     # (6.6) saturation speed of the centre, m/s: half the unicycles' v_max
  ridge: 1.0e-6                  # added to the scaled FIM so log det stays finite before the plume is seen

sweep:
  lane_spacing: 30.0             # lawnmower lanes 30 m apart: the plume is seen ~15 m from its centre within ~400 s of release
  speed: 1.0                     # same speed as the greedy's v_sat, so both cover ground equally fast
  margin: 10.0                   # lanes stay 10 m inside the region (the formation's half-size plus room)


horizon:                         # optsample.planning.horizon.HorizonPlanner, after the same sweep
  v_max: 1.0                     # centre speed limit, m/s: greedy's v_sat, so neither is faster
  omega_max: 0.2                 # centre turn rate, rad/s: turning radius 5 m at 1 m/s
  effort_weight: 1.0e-3          # rho of the effort term: only breaks ties where information is flat
  regularisation: 1.0e-6         # delta added to the scaled FIM: greedy's ridge, the same criterion
  solver: ipopt                  # sqpmethod+qrqp is the C-exportable option (slower here, see the bench)
  max_iter: 100                  # iteration limit per solve; warm-started solves need ~10-30
  margin_m: 1.0                  # clearance of the formation from the region's edge, m
  accel_max: null                # no acceleration limits: the formation controller has none either
  omega_accel_max: null
  discretisation: exact          # exact constant-input unicycle step (5.1)

horizons: [5]                    # one receding horizon: greedy_vs_horizon found N = 5..20 within 0.7 in log det

static:                          # optsample.design.exact_design on fixed sensors (one per agent)
  grid: 21                       # candidate positions per axis: 7 m apart inside the margin
  margin: 10.0                   # candidates stay 10 m inside the region, as the sweep's lanes
  ed_samples: 16                 # parameter samples of the ED network (source uniform in the region, t0 in the fit's range)
  criterion: D                   # log det of the FIM (6.4), the moving planners' criterion
  networks: [static-prior, static-ed, static-truth]   # static-truth is a bound: it is placed with the truth
logs: true                       # the first seed's moving mission logs (.npz), for optsample animate
