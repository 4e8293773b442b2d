# Problem 1 (thesis Sections 6.1 and 7.1): reproduce Table 7.2 from the three starts, with a
# Monte-Carlo over noise seeds and two baselines taking the same number of samples.
# optsample run problem1_table72 [--quick]   (issue 4; the default study of `optsample run`)
kind: problem1                   # the experiment module optsample.experiments.problem1
name: problem1_table72           # results go to results/problem1_table72 by default
seed: 0                          # base of every run's noise seed (seed + i for the i-th MC seed)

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
  steps: 1000                    # 1000 samples per agent (4000 in all): the sweep finds the plume by ~500 s, then >= 400 greedy steps
  Ts: 1.0                        # sampling time, s; not in the thesis; 1 m between samples at 1 m/s
  t_start: 0.0                   # sampling starts at t = 0, 30 s before the release (Table 7.1's t0 = 30 s)
  substeps: 5                    # control period Ts/5 = 0.2 s: short beside 1/alpha = 1 s, so the held feedback does not oscillate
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
  every: 10                      # estimator period p (6.1): a fit every 10 samples per agent (10 s)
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

monte_carlo:
  seeds: 20                      # noise seeds per start (issue 4: >= 20)

baselines:
  static: true                   # the formation stays at its start for the whole mission
  lawnmower: true                # the sweep for the whole mission (same samples as the greedy)
  seeds: 10                      # baseline seeds per start (the first 10 Monte-Carlo seeds): bounds the run time

targets:                         # issue 4's targets: relative for D and C0, absolute (m, s) for x0, y0, t0
  Dxx: 0.02                      # 2 % relative
  Dyy: 0.02                      # 2 % relative
  Dxy: 0.10                      # 10 % relative (Dxy is small, -0.01)
  C0: 0.02                       # 2 % relative
  x0: 0.5                        # m
  y0: 0.5                        # m
  t0: 2.0                        # s (the thesis missed by 5.7 s from (20, 20))

output:
  figures: true                  # trajectories, estimates with CRLB bands, true vs estimated plume, log det
  logs: true                     # the first seed's mission logs as .npz
  animation: false               # one GIF per start of the greedy mission (optsample animate draws any log later)
