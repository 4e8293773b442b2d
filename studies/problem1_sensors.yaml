# Problem 1 (Table 7.2's case) with a realistic sensor instead of Gaussian noise: a detection
# limit, a first-order lag, 1 % gross outliers and 5 % dropouts (sensor.preset: realistic, each
# number argued in optsample/experiments/sensing.py, realistic_problem1), greedy D-optimal from the
# three starts, the same seeds as problem1_table72.
#   optsample run problem1_sensors                       # the plain loss (least squares, (6.1))
#   optsample run problem1_sensors --set fit.loss=huber --set fit.loss_scale=1.345 \
#       --out results/problem1_sensors_huber             # the robust loss, same seeds
# The fits model the sensor's lag (fit.sensor_lag: model, the schema's default: the robots know
# their sensor's time constant from its data sheet); --set fit.sensor_lag=ignore gives the fits
# that do not, and --set sensor.lag_tau=0 a sensor without lag.
# Both fits treat censored readings alike (fit.censored: bound, one-sided residuals), so the two
# runs differ only in the loss. See docs/sensors-and-baselines.md.
kind: problem1                   # the experiment module optsample.experiments.problem1
description: "Table 7.2 with a realistic sensor (limit, lag, outliers, dropouts); plain or robust loss"  # shown to the reader

sensor:
  preset: realistic              # the case of this study; every setting of the preset is sensing.realistic_problem1's
fit:
  trust:
    rule: relative-std           # as problem1_table72 (the reproduction's hand-over), so the only change is the sensor
baselines:
  static: false                  # the static formation never sees the plume: nothing to learn about the sensor
  lawnmower: false               # the question is the fit's loss on the greedy design, not the design
