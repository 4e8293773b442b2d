/* example_fit.c -- fit the plume model to samples in a CSV file with the generated functions.
 *
 * Usage:  ./example_fit SAMPLES.csv THETA0 [WIND]
 *   SAMPLES.csv  one sample per line: OSM_Q_DIM coordinates then the measured concentration,
 *                e.g. "x,y,t,c" for the 2-D model (m, m, s, concentration). Lines that do not
 *                start with a number (a header, "# comments") are skipped; rows with a NaN or
 *                inf are dropped and counted. Any number of samples (>= OSM_N_PARAMS).
 *   THETA0       the start, OSM_N_PARAMS comma-separated values in OSM_PARAM_NAMES order.
 *   WIND         the known wind, OSM_WIND_DIM comma-separated values in m/s (default zeros).
 *
 * Method: Levenberg-Marquardt. With at most OSM_BATCH_SIZE samples each proposal is one call of
 * osm_gn_step (the samples padded to the batch with weight 0). With more, the samples are split
 * into batches, the normal equations of each batch (osm_gn_normal) are summed, and the damped
 * system (A + mu diag(A)) dz = -g is solved here by a Cholesky factor: the same step.
 * A step is accepted when the cost at the new theta is lower and no parameter moves by more than
 * MAX_SCALED_STEP scales; otherwise the damping mu grows tenfold. Parameters are scaled by
 * s_j = max(|theta0_j|, typical_j) (OSM_TYPICAL_SCALE). Stops when an accepted scaled step is
 * below 1e-10 (relative), the cost stops decreasing, no descent is left (mu > 1e12), or after
 * MAX_ITER iterations. converged = 0 when no step was ever accepted (e.g. a start whose plume
 * misses every sample: the data carry no gradient towards the source; start closer, e.g. from
 * optsample's global_start) or the iterations ran out.
 *
 * Output: one "name = value" line per parameter (%.17g), then cost, n_samples, n_dropped,
 * n_batches, n_iter and converged (1 or 0). Exit status 0 when converged, 1 when not, 2 on bad
 * input.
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
#define P OSM_N_PARAMS

typedef struct {
  double* q;      /* [n_batches * OSM_BATCH_SIZE][OSM_Q_DIM] */
  double* y;      /* [n_batches * OSM_BATCH_SIZE] */
  double* weight; /* 1 for a sample, 0 for padding */
  int n, n_batches;
  double wind[OSM_WIND_DIM];
  double scale[P];
} Samples;

static int parse_list(const char* text, double* out, int n, const char* what) {
  const char* s = text;
  int i;
  for (i = 0; i < n; ++i) {
    char* end;
    out[i] = strtod(s, &end);
    if (end == s || (i < n - 1 && *end != ',')) {
      fprintf(stderr, "example_fit: %s needs %d comma-separated numbers, got \"%s\"\n", what, n,
              text);
      return -1;
    }
    s = i < n - 1 ? end + 1 : end;
  }
  if (*s != '\0') {
    fprintf(stderr, "example_fit: %s has more than %d numbers: \"%s\"\n", what, n, text);
    return -1;
  }
  return 0;
}

/* Reads every row, pads to whole batches; returns the number of samples kept, -1 on error. */
static int read_csv(const char* path, Samples* d, int* n_dropped) {
  char line[MAX_LINE];
  int n = 0, cap = 0, lineno = 0, i, j;
  FILE* fh = fopen(path, "r");
  if (!fh) {
    fprintf(stderr, "example_fit: cannot open %s\n", path);
    return -1;
  }
  d->q = d->y = d->weight = 0;
  *n_dropped = 0;
  while (fgets(line, sizeof line, fh)) {
    double row[OSM_Q_DIM + 1];
    char* s = line;
    int finite = 1;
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
    if (n == cap) {
      cap = cap ? 2 * cap : OSM_BATCH_SIZE;
      d->q = (double*) realloc(d->q, sizeof(double) * (size_t) cap * OSM_Q_DIM);
      d->y = (double*) realloc(d->y, sizeof(double) * (size_t) cap);
      if (!d->q || !d->y) {
        fprintf(stderr, "example_fit: out of memory\n");
        fclose(fh);
        return -1;
      }
    }
    for (j = 0; j < OSM_Q_DIM; ++j) d->q[(long) n * OSM_Q_DIM + j] = row[j];
    d->y[n] = row[OSM_Q_DIM];
    ++n;
  }
  fclose(fh);
  if (n == 0) return 0;
  d->n = n;
  d->n_batches = (n + OSM_BATCH_SIZE - 1) / OSM_BATCH_SIZE;
  cap = d->n_batches * OSM_BATCH_SIZE;
  d->q = (double*) realloc(d->q, sizeof(double) * (size_t) cap * OSM_Q_DIM);
  d->y = (double*) realloc(d->y, sizeof(double) * (size_t) cap);
  d->weight = (double*) malloc(sizeof(double) * (size_t) cap);
  if (!d->q || !d->y || !d->weight) {
    fprintf(stderr, "example_fit: out of memory\n");
    return -1;
  }
  for (i = 0; i < cap; ++i) d->weight[i] = i < n ? 1.0 : 0.0;
  for (i = n; i < cap; ++i) { /* padded rows: a copy of the first sample, weight 0 */
    for (j = 0; j < OSM_Q_DIM; ++j) d->q[(long) i * OSM_Q_DIM + j] = d->q[j];
    d->y[i] = 0.0;
  }
  return n;
}

/* (M + mu diag(M)) x = b by a Cholesky factor; returns 0 when M + mu diag(M) is not positive
 * definite. */
static int damped_solve(const double* m, double mu, const double* b, double* x) {
  double l[P * P];
  int i, j, k;
  for (j = 0; j < P; ++j) {
    double d = m[j * P + j] * (1.0 + mu);
    for (k = 0; k < j; ++k) d -= l[j * P + k] * l[j * P + k];
    if (!(d > 0.0)) return 0;
    l[j * P + j] = sqrt(d);
    for (i = j + 1; i < P; ++i) {
      double s = m[j * P + i]; /* symmetric: M[i][j] */
      for (k = 0; k < j; ++k) s -= l[i * P + k] * l[j * P + k];
      l[i * P + j] = s / l[j * P + j];
    }
  }
  for (i = 0; i < P; ++i) { /* L z = b */
    double s = b[i];
    for (k = 0; k < i; ++k) s -= l[i * P + k] * x[k];
    x[i] = s / l[i * P + i];
  }
  for (i = P - 1; i >= 0; --i) { /* L^T x = z */
    double s = x[i];
    for (k = i + 1; k < P; ++k) s -= l[k * P + i] * x[k];
    x[i] = s / l[i * P + i];
  }
  return 1;
}

/* The damped Gauss-Newton proposal at theta: trial, the cost at theta, ok. 0 on success. */
static int propose(const Samples* d, const double* theta, double mu, double* trial, double* cost,
                   double* ok) {
  double grad[P];
  int b, j, k;
  if (d->n_batches == 1)
    return osm_gn_step_eval(theta, d->q, d->y, d->weight, d->wind, d->scale, &mu, trial, cost,
                            grad, ok);
  {
    double a[P * P], ab[P * P], gb[P], cb, dz[P], minus_g[P];
    for (k = 0; k < P * P; ++k) a[k] = 0.0;
    for (j = 0; j < P; ++j) grad[j] = 0.0;
    *cost = 0.0;
    for (b = 0; b < d->n_batches; ++b) {
      long off = (long) b * OSM_BATCH_SIZE;
      if (osm_gn_normal_eval(theta, d->q + off * OSM_Q_DIM, d->y + off, d->weight + off, d->wind,
                             d->scale, ab, gb, &cb))
        return -1;
      for (k = 0; k < P * P; ++k) a[k] += ab[k];
      for (j = 0; j < P; ++j) grad[j] += gb[j];
      *cost += cb;
    }
    for (j = 0; j < P; ++j) minus_g[j] = -grad[j];
    *ok = damped_solve(a, mu, minus_g, dz) ? 1.0 : 0.0;
    for (j = 0; j < P; ++j) trial[j] = theta[j] + (*ok != 0.0 ? d->scale[j] * dz[j] : 0.0);
  }
  return 0;
}

int main(int argc, char* argv[]) {
  static const char* names[P] = OSM_PARAM_NAMES;
  static const double typical[P] = OSM_TYPICAL_SCALE;
  Samples d;
  double theta[P], trial[P], next[P];
  double cost, cost_trial, ok, ok_next, mu = 1e-3;
  int n, n_dropped, j, it, n_iter = 0, n_accepted = 0, converged = 0;

  if (argc < 3 || argc > 4) {
    fprintf(stderr, "usage: %s SAMPLES.csv THETA0 [WIND]   (THETA0: %d values", argv[0], P);
    for (j = 0; j < P; ++j) fprintf(stderr, "%s%s", j ? "," : " ", names[j]);
    fprintf(stderr, ")\n");
    return 2;
  }
  if (parse_list(argv[2], theta, P, "THETA0")) return 2;
  for (j = 0; j < OSM_WIND_DIM; ++j) d.wind[j] = 0.0;
  if (argc == 4 && parse_list(argv[3], d.wind, OSM_WIND_DIM, "WIND")) return 2;
  n = read_csv(argv[1], &d, &n_dropped);
  if (n < 0) return 2;
  if (n < P) {
    fprintf(stderr, "example_fit: %d finite samples, need at least %d (one per parameter)\n", n,
            P);
    return 2;
  }
  if (n_dropped > 0) fprintf(stderr, "example_fit: dropped %d rows with NaN or inf\n", n_dropped);
  for (j = 0; j < P; ++j) d.scale[j] = fabs(theta[j]) > typical[j] ? fabs(theta[j]) : typical[j];

  if (propose(&d, theta, mu, trial, &cost, &ok)) return 1;
  for (it = 0; it < MAX_ITER; ++it) {
    double step = 0.0;
    int big = 0;
    n_iter = it + 1;
    if (ok == 0.0) { /* singular normal matrix: damp more */
      mu = mu > 0.0 ? 10.0 * mu : 1e-6;
      if (mu > 1e12) break;
      if (propose(&d, theta, mu, trial, &cost, &ok)) return 1;
      continue;
    }
    /* the proposal at the trial point gives the cost there (and the next proposal) */
    if (propose(&d, trial, mu, next, &cost_trial, &ok_next)) return 1;
    for (j = 0; j < P; ++j) {
      double dz = fabs(trial[j] - theta[j]) / d.scale[j];
      if (!(dz <= MAX_SCALED_STEP)) big = 1;
    }
    if (isfinite(cost_trial) && cost_trial < cost && !big) {
      double decrease = cost - cost_trial;
      ++n_accepted;
      for (j = 0; j < P; ++j) {
        double dz = fabs(trial[j] - theta[j]) / d.scale[j];
        double zj = fabs(theta[j]) / d.scale[j];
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
      if (propose(&d, theta, mu, trial, &cost, &ok)) return 1;
    }
  }
  for (j = 0; j < P; ++j) printf("%s = %.17g\n", names[j], theta[j]);
  printf("cost = %.17g\n", cost);
  printf("n_samples = %d\n", n);
  printf("n_dropped = %d\n", n_dropped);
  printf("n_batches = %d\n", d.n_batches);
  printf("n_iter = %d\n", n_iter);
  printf("converged = %d\n", converged);
  free(d.q);
  free(d.y);
  free(d.weight);
  return converged ? 0 : 1;
}
