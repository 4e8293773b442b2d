/* gn_step.c -- call the exported Gauss-Newton step from C.
 *
 * Build (from the checkout's root):
 *   optsample codegen --out gen --no-rhc --batch-size 64
 *   gcc -std=c99 -O2 -Wall -I gen examples/gn_step.c gen/optsample_gen.c -lm -o gn_step
 *   ./gn_step
 *
 * It makes OSM_BATCH_SIZE noise-free samples of the Table 7.1 plume with osm_plume_eval, starts
 * 5 % away from the truth (10 m for the source), and iterates osm_gn_step (one damped Gauss-Newton
 * step in scaled parameters) as Levenberg-Marquardt: a step is kept when the cost at the new theta
 * (osm_gn_step's cost output at its input) is lower, and the damping falls tenfold; otherwise the
 * damping grows tenfold (a NaN cost, an inadmissible theta, is never lower). It prints the cost of
 * every accepted step, then one "name = value" line per parameter. Exit status 0 when the fit is
 * within 1e-6 (relative) of the truth.
 */
#include <math.h>
#include <stdio.h>

#include "optsample_gen.h"

#define N OSM_BATCH_SIZE
#define P OSM_N_PARAMS

int main(void) {
  static const char* names[] = OSM_PARAM_NAMES;
  const double truth[P] = {0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0}; /* Table 7.1 */
  double theta[P] = {0.0735, 0.0665, -0.0105, 5.25e6, 90.0, 70.0, 31.5};
  double q[3 * N], y[N], weight[N], wind[2] = {0.0, 0.0}, scale[P];
  double damping = 1e-3, next[P], cost, gradient[P], ok;
  int i, it, good = 1;

  for (i = 0; i < N; ++i) { /* 8 x 8 points around the source, at times 130 .. 830 s */
    q[3 * i + 0] = 80.0 + 6.0 * ((i % 8) - 3.5);
    q[3 * i + 1] = 80.0 + 6.0 * (((i / 8) % 8) - 3.5);
    q[3 * i + 2] = 130.0 + 700.0 * (double)i / (N - 1);
    if (osm_plume_eval(&q[3 * i], truth, wind, &y[i])) return 2;
    weight[i] = 1.0; /* 1 / noise_std^2 */
  }
  for (i = 0; i < P; ++i) scale[i] = fabs(theta[i]); /* scaled parameters z = theta / scale */
  if (osm_gn_step_eval(theta, q, y, weight, wind, scale, &damping, next, &cost, gradient, &ok))
    return 2;
  printf("start: cost = %.6e\n", cost);
  for (it = 0; it < 100 && cost > 1e-20 && damping < 1e12; ++it) {
    double trial_next[P], trial_cost;
    if (osm_gn_step_eval(next, q, y, weight, wind, scale, &damping, trial_next, &trial_cost,
                         gradient, &ok))
      return 2;
    if (trial_cost < cost) { /* accept: theta <- next, and next <- the step from there */
      for (i = 0; i < P; ++i) theta[i] = next[i];
      cost = trial_cost;
      damping = fmax(damping / 10.0, 1e-12);
      printf("iteration %2d: cost = %.6e\n", it, cost);
      for (i = 0; i < P; ++i) next[i] = trial_next[i];
    } else { /* reject: a more damped step from theta */
      damping *= 10.0;
      if (osm_gn_step_eval(theta, q, y, weight, wind, scale, &damping, next, &cost, gradient, &ok))
        return 2;
    }
  }
  for (i = 0; i < P; ++i) {
    printf("%s = %.10g\n", names[i], theta[i]);
    if (fabs(theta[i] - truth[i]) > 1e-6 * fabs(truth[i])) good = 0;
  }
  return good ? 0 : 1;
}
