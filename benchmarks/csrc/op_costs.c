/* Throughput cost (ns per operation) of the operations counted in a kernel, with 8 independent
 * chains so the measurement is throughput, not latency. Prints "name ns" lines. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <time.h>

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define N 4000000L
/* 8 independent chains held in registers: the cost measured is throughput, not latency */
#define STEP(x) x = OP(x)
#define BENCH(name, init)                                                       \
  {                                                                            \
    volatile double seed = 0.37;                                               \
    double best = 1e9;                                                         \
    for (int rep = 0; rep < 5; rep++) {                                        \
      double a0 = init + seed, a1 = a0 + 1e-3, a2 = a0 + 2e-3, a3 = a0 + 3e-3;  \
      double a4 = a0 + 4e-3, a5 = a0 + 5e-3, a6 = a0 + 6e-3, a7 = a0 + 7e-3;    \
      double t0 = now();                                                       \
      for (long i = 0; i < N; i++) {                                           \
        STEP(a0); STEP(a1); STEP(a2); STEP(a3);                                \
        STEP(a4); STEP(a5); STEP(a6); STEP(a7);                                \
      }                                                                        \
      double dt = (now() - t0) / (N * 8.0) * 1e9;                              \
      if (dt < best) best = dt;                                                \
      seed = a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7;                            \
    }                                                                          \
    printf("%s %.4f\n", name, best);                                           \
  }

int main(void) {
  volatile double c = 1.0000001, d = 0.9999999;
  double cc = c, dd = d;
#define OP(x) (x + cc)
  BENCH("add", 0.5)
#undef OP
#define OP(x) (x * cc)
  BENCH("mul", 0.5)
#undef OP
#define OP(x) (x / cc)
  BENCH("div", 0.5)
#undef OP
#define OP(x) (sqrt(x) + dd)
  BENCH("sqrt", 0.5)
#undef OP
#define OP(x) (sin(x) + dd)
  BENCH("trig", 0.5)
#undef OP
#define OP(x) (exp(x * 1e-9) + dd - 1.0)
  BENCH("exp", 0.5)
#undef OP
#define OP(x) (pow(x, 0.6666) + dd - 1.0)
  BENCH("pow", 0.5)
#undef OP
#define OP(x) (fabs(x) * -dd)
  BENCH("abs_sign", -0.5)
#undef OP
  return 0;
}
