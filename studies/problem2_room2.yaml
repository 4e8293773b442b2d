# Problem 2, room 2 (thesis Sec. 7.2, Fig. 7.6): find the contaminated inlet of a
# ventilated, walled room. Estimation only against switching to anemotaxis, for each local model,
# with pure anemotaxis and chemotaxis as baselines. Every value the thesis leaves open is set
# here with its reason (docs/thesis-notes.md, "What the thesis leaves open").
kind: problem2
name: problem2_room2
description: "Room 2 (clean inlet A beside the contaminated one): estimation-only vs switching (seek while the fit localises the source and passes a chi-square test, else anemotaxis), four local models, two baselines"
seed: 0

room:
  # The whole room, as optsample.world.rooms documents it (the thesis took it from Comsol and gives
  # none of its set-up); the flow and the plume are computed from these values and cached on disk.
  name: room2
  width: 160.0        # m; the thesis's figures span about 0-160 m
  height: 160.0       # m
  spacing: 4.0        # m; 40 x 40 cells: walls 2 cells thick, openings 4 cells wide, the flow solves in seconds
  walls:              # [x_min, y_min, x_max, y_max], m: two staggered walls make the non-convex S-shaped passage
    - [52.0, 0.0, 60.0, 104.0]     # first wall, from the floor; 56 m gap above it
    - [100.0, 56.0, 108.0, 160.0]  # second wall, from the ceiling; 56 m gap below it
  inlets:
    # 16 m (4 cells) supply high on the left edge; 0.5 m/s is a typical supply-diffuser speed;
    # concentration 1 is the release concentration, the unit of the field
    - {name: contaminated, p0: [0.0, 120.0], p1: [0.0, 136.0], speed: 0.5, concentration: 1.0}
    # clean inlet A right below the contaminated one, twice as fast: it dominates the left bay's
    # air, so upwind leads to A rather than to the source (Fig. 7.6)
    - {name: A, p0: [0.0, 96.0], p1: [0.0, 112.0], speed: 1.0, concentration: 0.0}
  outlets:
    # exhaust low on the far (right) edge, so the air crosses the whole passage
    - {name: outlet, p0: [160.0, 8.0], p1: [160.0, 24.0], pressure: 0.0}
    # outlet B in the floor of the left bay, beside inlet A (Fig. 7.6)
    - {name: B, p0: [12.0, 0.0], p1: [28.0, 0.0], pressure: 0.0}
  viscosity: 0.5      # m^2/s; eddy viscosity ~ 0.005 U L for a ventilated hall (U = 0.5 m/s, L = 160 m): steady laminar model
  diffusivity: 0.5    # m^2/s; turbulent Schmidt number ~ 1: the contaminant mixes like momentum
  scheme: hybrid      # flow convection: central where the cell Peclet number <= 2, upwind elsewhere
  limiter: van_leer   # transport: second-order TVD, no over- or undershoots
  t_end: 3600.0       # s; mean residence time is about 2800 s: one hour lets the plume fill the room
  snapshot_dt: 30.0   # s; the plume changes little in 30 s (a cell's transit takes ~8 s)

formation:
  shape: square   # four agents: enough to see a plane's gradient and a local plume's curvature
  size: 8.0       # m; two flow cells (4 m) per side so the agents sample different cells, small beside the 56 m openings

controller:
  gamma: 1.0      # 1/s; consensus (4.1) settles within a few 2 s samples
  alpha: 0.5      # 1/s; tracking gain of (4.8), slower than 1/Ts so the zero-order hold stays stable
  k: 0.2          # 1/s; coupling of (4.8), keeps the shape while the centre turns
  d: 1.0          # m; sensor ahead of the axis: omega = u/d stays moderate at 1 m/s
  v_max: 2.0      # m/s; twice the reference speed, room to catch up after a turn
  omega_max: 0.5  # rad/s; omega_max * Ts = 1 rad per step: larger makes the held controls chatter (measured)

no_fly:
  margin_m: 8.0        # m; formation circumradius 5.7 m + 2.3 m for tracking error (measured below 2 m)
  grid_spacing_m: 2.0  # m; A* grid, half a flow cell; the walls lie on multiples of 4 m so it rasterises them exactly

measurement:
  noise_std: 0.01   # concentration units; 1% of the release concentration (the field's unit)

mission:
  Ts: 2.0         # s; a sample every 2 s, the plume changes little over a 4 m cell's transit (~8 s)
  steps: 600      # 1200 s: at 1 m/s a few times the ~250 m A* path from the farthest start
  t_start: 1200.0 # s after the release began: the plume fills the first bay and the corridor (flow solved to t_end = 3600 s)

fit:
  every: 10            # the estimator period p: a fit every 20 s (10 samples per agent)
  min_samples: 40      # more than 5x the 7 parameters before the first fit
  trust_rel_std: 0.1   # the mission's trust flag (logged only; the switch uses switch.rule below)
  method: gauss-newton # local NLS warm-started from the last estimate, as (6.1)
  max_iter: 50         # a fit that has not converged in 50 steps counts as failed and the last estimate is kept
  global_every: 5      # (used only with global_start.enabled) the search at every 5th untrusted fit
  global_start:
    enabled: false     # the thesis's warm starts only (a global search over the room was tried: 2 min per mission, and its fits failed too)
    t0_min: -1200.0    # s; (used only when enabled) release times searched ...
    t0_max: 1200.0     # s; ... up to here

models:
  diffusion:      # (3.7) with V = 0, the thesis's normalisation (the reproduction's default)
    name: diffusion-2d
    options: {normalisation: thesis}
    wind: zero
    window_s: 0.0     # every sample so far, as (6.1)
    prior: {Dxx: 0.5, Dyy: 0.5, Dxy: 0.0, C0: 1.0e+6, x0: 80.0, y0: 80.0, t0: 0.0}  # D = the room's diffusivity; C0 gives c ~ 1 at 1000 s; source: the room's centre (nothing known but the region); t0: the release starts at 0
  advection:      # (3.7) with the wind measured at the agents (mean over the latest step)
    name: advection-diffusion-2d
    options: {normalisation: thesis}
    wind: measured
    window_s: 0.0
    prior: {Dxx: 0.5, Dyy: 0.5, Dxy: 0.0, C0: 1.0e+6, x0: 80.0, y0: 80.0, t0: 0.0}  # as diffusion
  continuous:     # (6.7) as printed (the thesis's form, for the reproduction)
    name: continuous-source
    options: {form: thesis}
    wind: zero
    window_s: 0.0
    prior: {K: 0.5, q0: 0.1, x0: 80.0, y0: 80.0, t0: 0.0}  # K = the room's diffusivity; q0 gives c ~ 1 at 20 m after 1000 s
  local:          # not in the thesis: (3.7), V = 0, fitted to the last 60 s of samples only (a local model in time and space)
    name: diffusion-2d
    options: {normalisation: thesis}
    wind: zero
    window_s: 60.0    # 30 samples per agent: the formation's recent neighbourhood
    prior: {Dxx: 0.5, Dyy: 0.5, Dxy: 0.0, C0: 1.0e+6, x0: 80.0, y0: 80.0, t0: 0.0}  # as diffusion

  surrogate:      # the Chapter 8 surrogate of an inlet jet (optsample.models.surrogate) on the room's outer wall: estimates s (where along the wall), q0, background
    name: surrogate
    # d, V, nu, D are fixed. Assumed known to the robots, as the room's drawings and the flow model's
    # eddy values, not taken from which inlet is contaminated: d = 16 m, the width of every supply of
    # the room; V = 0.75 m/s, the mean speed of the room's supplies of 0.5 and 1.0 m/s (the robots do not know which
    # supply carries the contaminant); nu = D = 0.5 m^2/s, the eddy viscosity and diffusivity of the room
    # boundary: room, the inlet lies on the room's outer wall and blows along its inward normal (the
    # robots know the room's outline; a supply sits in a wall); a free fit put it behind a wall
    options: {inlet_width: 16.0, inlet_speed: 0.75, viscosity: 0.5, diffusivity: 0.5, boundary: room}
    wind: zero        # the surrogate carries its own jet; the wind is not an input
    window_s: 0.0
    wall_search_m: 4.0  # m; every fit starts from the best inlet position on a 4 m (one flow cell) search along the wall, q0 and background solved linearly there
    prior: {s: 0.0, q0: 192.0, background: 0.0}  # s = 0: the room's first corner (nothing known; the search along the wall replaces it); q0 = c_in V d^2 with c_in = 1, the field's unit; no background

# the 'local' model is not run by default (its windowed fits failed as the others); add
# estimation-local / switching-local here to run it
strategies: [estimation-diffusion, switching-diffusion, estimation-advection, switching-advection,
             estimation-continuous, switching-continuous, estimation-surrogate, switching-surrogate,
             anemotaxis, chemotaxis, infotaxis, ste]  # ste: 1-2.5 min per --quick mission

switch:             # when a switching strategy seeks its estimate (one setting for every room, nothing from the truth)
  rule: localised   # seek while the latest fit's CRLB std of x0 and y0 < length_m and its residuals pass a chi-square test against noise_std and the model error; anemotaxis otherwise (also the switch back)
  length_m: null    # null: the formation's size (11.3 m, the square's diagonal): the formation knows where the source is to within its own extent
  alpha: 0.001      # chi-square level: a fit that matches the data to the stated noise is rejected 1 time in 1000
  model_error: 0.2  # relative model error kappa of that test: residual variance noise_std^2 + (0.2 C)^2, C the fit's prediction; calibrated on room 1 only (0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.5; 8 starts x 2 seeds; docs/problem2.md), the same in every room

seek:
  speed: 1.0          # m/s; reference top speed (a walking-pace ground robot)
  tau: 8.0            # s; low-pass (6.9): path pieces of at most speed*tau - advance_radius = 7 m keep the reference below speed
  advance_radius: 1.0 # m; corner cut at each waypoint, well inside the 2.3 m slack of the no-fly margin
  arrive_radius: 2.0  # m; one planning cell: hold at the target

anemotaxis:
  speed: 1.0          # m/s; as seek, so the strategies compare at equal speed
  wind_floor: 0.02    # m/s; an anemometer's resolution: weaker wind gives no direction (explore instead)
  lookahead_m: 2.0    # m; one planning cell: turn before touching the no-fly edge
  turn_step_deg: 15.0 # deg; resolution of the wall-sliding search
  max_turn_deg: 75.0  # deg; a wall that turns upwind by more stops the formation (upwind runs into the wall, as at an inlet)

chemotaxis:
  speed: 1.0          # m/s; as seek
  window_s: 20.0      # s; 10 samples per agent enter the local gradient
  min_t_stat: 3.0     # follow the gradient only when it is 3 standard errors from zero

# The field's baselines (docs/sensors-and-baselines.md). Set once from the rooms' scales, not from
# outcomes; the robots know the room's geometry and inlet speeds, never which inlet is contaminated.
infotaxis:            # Vergassola et al. 2007: a belief over the room's cells, binary detections
  speed: 1.0          # m/s; as seek
  step: 4.0           # m; one move: two planning cells
  threshold_sigma: 5.0  # a detection is a reading above 5 noise stds (and above a detection limit)
  rates: [0.1, 1000.0, 9]  # hits/s; the emission is unknown: belief over (cell, rate), 4 decades
  diffusivity: 5.0    # m^2/s; an effective spread, 10x the room's eddy diffusivity
  lifetime: null      # s; null: the room's mean residence time (free area / inflow)
  sensor_radius: 2.0  # m; one planning cell
  found_radius: 3.0   # m; above a belief cell's half-diagonal (2.83 m), below the 4 m a sensor gets to a source at a wall
  cell_spacing: 4.0   # m; belief cells: the room's flow grid

ste:                  # Bayesian source-term estimation on the robots' own computation of the flow
  speed: 1.0          # m/s; as seek
  step: 4.0           # m; one move
  snapshot_dt: 30.0   # s; as the room's stored snapshots
  rel_error: 0.3      # the upwind model's error against the truth's TVD transport
  n_draws: 128        # posterior draws for the information gain
  rates_openings: [0.01, 100.0, 25]  # release concentration of an inlet, log grid, 4 decades
  rates_cells: [0.01, 1000.0, 25]    # point sources, concentration m^2/s, log grid, 5 decades
  commit_std: 8.0     # m; go to the estimate once its spread is below the no-fly margin
  prefetch: 1         # the 3 x 3 cells around a new receptor in the same backward run

starts:             # eight starts spread over the three bays, in and out of the main stream (no choice of the lucky ones)
  - [140.0, 20.0]   # downstream, beside the outlet: the longest way, along the main stream
  - [80.0, 30.0]    # in the middle corridor, in the main stream
  - [30.0, 60.0]    # in the left bay under the inlet jet, in a recirculation
  - [140.0, 140.0]  # top of the right bay, a dead end away from the main stream
  - [20.0, 20.0]    # bottom of the left bay (room 2: beside outlet B)
  - [80.0, 100.0]   # top of the middle corridor, in the main stream
  - [125.0, 60.0]   # right bay just above the main stream's turn
  - [30.0, 140.0]   # left bay above the inlet jet, near the source

seeds: 10           # noise seeds per start (>= 10): the success rate counts 8 starts x 10 seeds = 80 runs per strategy
success:
  radius_m: 15.0    # m; the maximum is the inlet's cell (x = 2 m) and the centre can come no closer than the 8 m no-fly margin (~6 m); 15 m (about the 16 m inlet's width) counts a formation in front of the inlet and not one in a neighbouring bay
figures: true       # one path figure and one log det FIM figure per start
