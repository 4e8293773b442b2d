/* example_fit.c -- fit the plume model to samples in a CSV file with the generated functions.
 *
 * Usage:  ./example_fit SAMPLES.csv THETA0 [WIND]
 *   SAMPLES.csv  one sample per line: OSM_Q_DIM coordinates then the measured concentration,
 *                e.g. "x,y,t,c" for the 2-D model (m, m, s, concentration). Lines that do not
 *                start with a number (a header, "# comments") are skipped; rows with a NaN or
 *                inf are dropped and counted. At most OSM_BATCH_SIZE samples (regenerate the
 *                code with a larger batch size for more).
 *   THETA0       the start, OSM_N_PARAMS comma-separated values in OSM_PARAM_NAMES order.
 *   WIND         the known wind, OSM_WIND_DIM comma-separated values in m/s (default zeros).
 *
 * Method: Levenberg-Marquardt by iterating osm_gn_step. A step is accepted when the cost at the
 * new theta (osm_gn_step returns the cost at its input, so the next call gives it) is lower and
 * no parameter moves by more than MAX_SCALED_STEP scales; otherwise the damping mu grows
 * tenfold. Parameters are scaled by s_j = max(|theta0_j|, typical_j) (OSM_TYPICAL_SCALE). Stops
 * when an accepted scaled step is below 1e-10 (relative), the cost stops decreasing, no descent
 * is left (mu > 1e12), or after 200 iterations. converged = 0 when no step was ever accepted
 * (e.g. a start whose plume misses every sample: the data carry no gradient towards the
 * source; start closer, e.g. from optsample's global_start) or the iterations ran out.
 *
 * Output: one "name = value" line per parameter (%.17g), then cost, n_samples, n_dropped,
 * n_iter and converged (1 or 0). Exit status 0 on success, 2 on bad input, 1 on failure.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "optsample_gen.h"

#define MAX_LINE 4096
#define MAX_ITER 200
/* a step that moves a parameter by more than this many scales is rejected (damped further): it
 * only happens where the samples carry (almost) no information about theta */
#define MAX_SCALED_STEP 100.0

static int parse_list(const char* text, double* out, int n, const char* what) {
  const char* s = text;
  int i;
  for (i = 0; i < n; ++i) {
    char* end;
    out[i] = strtod(s, &end);
    if (end == s) {
      fprintf(stderr, "example_fit: %s needs %d comma-separated numbers, got \"%s\"\n", what, n,
              text);
      return -1;
    }
    s = end;
    if (i < n - 1) {
      if (*s != ',') {
        fprintf(stderr, "example_fit: %s needs %d comma-separated numbers, got \"%s\"\n", what,
                n, text);
        return -1;
      }
      ++s;
    }
  }
  if (*s != '\0') {
    fprintf(stderr, "example_fit: %s has more than %d numbers: \"%s\"\n", what, n, text);
    return -1;
  }
  return 0;
}

/* Reads up to OSM_BATCH_SIZE rows; returns the number kept, -1 on error. */
static int read_csv(const char* path, double* q, double* y, int* n_dropped) {
  char line[MAX_LINE];
  int n = 0, lineno = 0;
  FILE* fh = fopen(path, "r");
  if (!fh) {
    fprintf(stderr, "example_fit: cannot open %s\n", path);
    return -1;
  }
  *n_dropped = 0;
  while (fgets(line, sizeof line, fh)) {
    double row[OSM_Q_DIM + 1];
    char* s = line;
    int j, finite = 1;
    ++lineno;
    while (*s == ' ' || *s == '\t') ++s;
    if (!(*s == '-' || *s == '+' || *s == '.' || (*s >= '0' && *s <= '9') || *s == 'n' ||
          *s == 'N' || *s == 'i' || *s == 'I'))
      continue; /* header or comment */
    for (j = 0; j < OSM_Q_DIM + 1; ++j) {
      char* end;
      row[j] = strtod(s, &end);
      if (end == s) {
        fprintf(stderr, "example_fit: %s line %d: expected %d numbers\n", path, lineno,
                OSM_Q_DIM + 1);
        fclose(fh);
        return -1;
      }
      if (!isfinite(row[j])) finite = 0;
      s = end;
      while (*s == ' ' || *s == '\t') ++s;
      if (j < OSM_Q_DIM && *s == ',') ++s;
    }
    if (!finite) {
      ++*n_dropped;
      continue;
    }
    if (n >= OSM_BATCH_SIZE) {
      fprintf(stderr,
              "example_fit: %s has more than OSM_BATCH_SIZE = %d samples; regenerate the code "
              "with a larger batch size\n", path, OSM_BATCH_SIZE);
      fclose(fh);
      return -1;
    }
    for (j = 0; j < OSM_Q_DIM; ++j) q[(long) n * OSM_Q_DIM + j] = row[j];
    y[n] = row[OSM_Q_DIM];
    ++n;
  }
  fclose(fh);
  return n;
}

int main(int argc, char* argv[]) {
  static double q[OSM_BATCH_SIZE * OSM_Q_DIM], y[OSM_BATCH_SIZE], weight[OSM_BATCH_SIZE];
  static const char* names[OSM_N_PARAMS] = OSM_PARAM_NAMES;
  static const double typical[OSM_N_PARAMS] = OSM_TYPICAL_SCALE;
  double theta[OSM_N_PARAMS], trial[OSM_N_PARAMS], next[OSM_N_PARAMS], scale[OSM_N_PARAMS];
  double grad[OSM_N_PARAMS], wind[OSM_WIND_DIM];
  double cost, cost_trial, ok, ok_next, mu = 1e-3;
  int n, n_dropped, i, j, it, n_iter = 0, n_accepted = 0, converged = 0;

  if (argc < 3 || argc > 4) {
    fprintf(stderr, "usage: %s SAMPLES.csv THETA0 [WIND]   (THETA0: %d values", argv[0],
            OSM_N_PARAMS);
    for (j = 0; j < OSM_N_PARAMS; ++j) fprintf(stderr, "%s%s", j ? "," : " ", names[j]);
    fprintf(stderr, ")\n");
    return 2;
  }
  if (parse_list(argv[2], theta, OSM_N_PARAMS, "THETA0")) return 2;
  for (j = 0; j < OSM_WIND_DIM; ++j) wind[j] = 0.0;
  if (argc == 4 && parse_list(argv[3], wind, OSM_WIND_DIM, "WIND")) return 2;
  n = read_csv(argv[1], q, y, &n_dropped);
  if (n < 0) return 2;
  if (n < OSM_N_PARAMS) {
    fprintf(stderr, "example_fit: %d finite samples, need at least %d (one per parameter)\n", n,
            OSM_N_PARAMS);
    return 2;
  }
  if (n_dropped > 0) fprintf(stderr, "example_fit: dropped %d rows with NaN or inf\n", n_dropped);
  for (i = 0; i < OSM_BATCH_SIZE; ++i) weight[i] = i < n ? 1.0 : 0.0;
  for (i = n; i < OSM_BATCH_SIZE; ++i) { /* padded rows: any admissible point, weight 0 */
    for (j = 0; j < OSM_Q_DIM; ++j) q[(long) i * OSM_Q_DIM + j] = q[j];
    y[i] = 0.0;
  }
  for (j = 0; j < OSM_N_PARAMS; ++j) {
    scale[j] = fabs(theta[j]) > typical[j] ? fabs(theta[j]) : typical[j];
  }

  /* proposal at theta with damping mu; cost is the cost at theta */
  if (osm_gn_step_eval(theta, q, y, weight, wind, scale, &mu, trial, &cost, grad, &ok)) return 1;
  for (it = 0; it < MAX_ITER; ++it) {
    double step = 0.0;
    int big = 0;
    n_iter = it + 1;
    if (ok == 0.0) { /* singular normal matrix: damp more */
      mu = mu > 0.0 ? 10.0 * mu : 1e-6;
      if (mu > 1e12) break;
      if (osm_gn_step_eval(theta, q, y, weight, wind, scale, &mu, trial, &cost, grad, &ok))
        return 1;
      continue;
    }
    if (osm_gn_step_eval(trial, q, y, weight, wind, scale, &mu, next, &cost_trial, grad,
                         &ok_next))
      return 1;
    for (j = 0; j < OSM_N_PARAMS; ++j) {
      double dz = fabs(trial[j] - theta[j]) / scale[j];
      if (!(dz <= MAX_SCALED_STEP)) big = 1;
    }
    if (isfinite(cost_trial) && cost_trial < cost && !big) {
      double decrease = cost - cost_trial;
      ++n_accepted;
      for (j = 0; j < OSM_N_PARAMS; ++j) {
        double dz = fabs(trial[j] - theta[j]) / scale[j];
        double zj = fabs(theta[j]) / scale[j];
        if (dz / (1.0 + zj) > step) step = dz / (1.0 + zj);
        theta[j] = trial[j];
        trial[j] = next[j];
      }
      cost = cost_trial;
      ok = ok_next;
      if (step < 1e-10 || decrease <= 1e-15 * cost) {
        converged = 1;
        break;
      }
      mu = mu / 10.0 < 1e-12 ? 1e-12 : mu / 10.0;
    } else {
      mu *= 10.0;
      if (mu > 1e12) { /* no descent left: at a minimum to rounding, or no information */
        converged = n_accepted > 0;
        break;
      }
      if (osm_gn_step_eval(theta, q, y, weight, wind, scale, &mu, trial, &cost, grad, &ok))
        return 1;
    }
  }
  for (j = 0; j < OSM_N_PARAMS; ++j) printf("%s = %.17g\n", names[j], theta[j]);
  printf("cost = %.17g\n", cost);
  printf("n_samples = %d\n", n);
  printf("n_dropped = %d\n", n_dropped);
  printf("n_iter = %d\n", n_iter);
  printf("converged = %d\n", converged);
  return converged ? 0 : 1;
}
