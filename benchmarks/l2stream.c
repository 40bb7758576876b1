/* One core's read bandwidth at one FMA per float loaded: the arithmetic of a dense
   Bellman sweep (sum_x' P[x, u, x'] V[x'] reads each float of P once, for one
   multiply-add). benchmarks/dp.py compiles it (cc -O3 -march=native), runs it pinned to
   one core and reads one line: "<bytes> <GB/s>". Usage: l2stream WORKING_SET_BYTES.
   64 independent accumulators, so the loop is bound by loads, not by FMA latency. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define LANES 64

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

int main(int argc, char **argv) {
  size_t bytes = argc > 1 ? (size_t)atoll(argv[1]) : 163840;
  size_t n = (bytes / 4 + LANES - 1) / LANES * LANES;
  float *a = aligned_alloc(64, n * sizeof(float));
  if (!a) return 1;
  for (size_t i = 0; i < n; i++) a[i] = 1e-7f * (float)(i % 7);
  float acc[LANES] = {0};
  const float w = 1.0001f;
  size_t reps = (size_t)(2e9 / (double)(n * 4)) + 10;
  double best = 0.0;
  for (int trial = 0; trial < 15; trial++) {  /* the best of 15: noise only lowers it */
    double t = now();
    for (size_t r = 0; r < reps; r++)
      for (size_t i = 0; i < n; i += LANES)
        for (int j = 0; j < LANES; j++) acc[j] += a[i + j] * w;
    double rate = (double)n * 4 * reps / (now() - t) / 1e9;
    if (rate > best) best = rate;
  }
  float s = 0.0f;
  for (int j = 0; j < LANES; j++) s += acc[j];
  printf("%zu %.2f %g\n", n * 4, best, s); /* s: keeps the loop alive */
  return 0;
}
