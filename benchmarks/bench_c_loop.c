/* Native C loop over the generated controllers: nanoseconds per call.
 *
 * Built by bench_compiled.py together with the generated pose_controller.c and
 * tracker.c (cc -std=c99 -O2). Inputs are fixed pseudo-random rows (a linear
 * congruential generator, so every run sees the same numbers); each pass calls the
 * entry point once per row; the median over passes is printed as "NAME ns_per_call".
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "pose_controller.h"
#include "tracker.h"

#define ROWS 100000
#define PASSES 9

static double uniform(unsigned long *state, double lo, double hi)
{
  *state = (*state * 6364136223846793005UL + 1442695040888963407UL) & 0xffffffffffffUL;
  return lo + (hi - lo) * (double)(*state) / (double)0xffffffffffffUL;
}

static double seconds(void)
{
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int by_value(const void *a, const void *b)
{
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}

static double median(double *t, int n)
{
  qsort(t, (size_t)n, sizeof(double), by_value);
  return t[n / 2];
}

int main(void)
{
  static double x3[ROWS][3], x4[ROWS][4], ref[ROWS][6];
  const double goal[3] = {0.0, 0.0, 0.0};
  double u[2], t[PASSES], t0;
  volatile double sink = 0.0;
  unsigned long state = 12345UL;
  int i, j, p, rc = 0;
  tracker_state s;

  for (i = 0; i < ROWS; ++i) {
    for (j = 0; j < 3; ++j) x3[i][j] = uniform(&state, -3.0, 3.0);
    for (j = 0; j < 4; ++j) x4[i][j] = uniform(&state, -3.0, 3.0);
    for (j = 0; j < 6; ++j) ref[i][j] = uniform(&state, -2.0, 2.0);
  }
  for (p = 0; p < PASSES; ++p) {
    t0 = seconds();
    for (i = 0; i < ROWS; ++i) {
      rc |= pose_controller(x3[i], goal, u);
      sink += u[0] + u[1];
    }
    t[p] = (seconds() - t0) / ROWS;
  }
  printf("pose_controller %.1f\n", 1e9 * median(t, PASSES));
  for (p = 0; p < PASSES; ++p) {
    t0 = seconds();
    for (i = 0; i < ROWS; ++i) {
      rc |= tracker(x4[i], ref[i], u);
      sink += u[0] + u[1];
    }
    t[p] = (seconds() - t0) / ROWS;
  }
  printf("tracker %.1f\n", 1e9 * median(t, PASSES));
  for (p = 0; p < PASSES; ++p) {
    tracker_init(&s, 1.0);
    t0 = seconds();
    for (i = 0; i < ROWS; ++i) {
      rc |= tracker_step(&s, x3[i], ref[i], 0.01, u);
      sink += u[0] + u[1];
    }
    t[p] = (seconds() - t0) / ROWS;
  }
  printf("tracker_step %.1f\n", 1e9 * median(t, PASSES));
  printf("rc %d sink %g\n", rc, (double)sink);
  return 0;
}
