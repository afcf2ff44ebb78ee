/* Times the generated C step (CasADi codegen) in a C loop: the observer state is fed back, the
 * measured inputs come from a recorded closed-loop run. Usage: step_loop IN OUT N
 * IN: doubles [K, stride, then K rows of the step's flat inputs]; OUT: N latencies (ns, int64)
 * followed by the u and state_next of the first min(K, N) samples. */
#define _POSIX_C_SOURCE 200112L
#define _ISOC11_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "arm3.h"

/* the kernel timed: -DSTEP=arm3_step_lumped (default) or -DSTEP=arm3_step (raw parameters) */
#ifndef STEP
#define STEP arm3_step_lumped
#endif
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(suffix) CAT(STEP, suffix)

static long long now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

int main(int argc, char **argv) {
  if (argc != 4) return 1;
  FILE *fin = fopen(argv[1], "rb");
  double head[2];
  if (!fin || fread(head, sizeof(double), 2, fin) != 2) return 2;
  long K = (long)head[0], stride = (long)head[1], N = atol(argv[3]), k, i;
  double *rows = malloc(sizeof(double) * K * stride);
  if (fread(rows, sizeof(double), K * stride, fin) != (size_t)(K * stride)) return 3;
  fclose(fin);
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_in = F(_n_in)(), n_out = F(_n_out)();
  F(_work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double **arg = malloc(sizeof(double *) * sz_arg);
  double **res = malloc(sizeof(double *) * sz_res);
  casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  /* 64-byte aligned work and argument buffers: with the stack's and malloc's alignment, which
   * changes from process to process (ASLR), the median of a run moved between 175 and 245 ns */
  double *w = aligned_alloc(64, sizeof(double) * ((sz_w + 8) / 8 * 8));
  static double in[128] __attribute__((aligned(64))), out[64] __attribute__((aligned(64)));
  long off_in[32], off_out[16], pos = 0, obs_at = -1, obs_len = 0;
  for (i = 0; i < n_in; i++) {
    off_in[i] = pos;
    if (strcmp(F(_name_in)(i), "state") == 0) { obs_at = pos; obs_len = F(_sparsity_in)(i)[0]; }
    pos += F(_sparsity_in)(i)[0];
  }
  for (i = 0, pos = 0; i < n_out; i++) { off_out[i] = pos; pos += F(_sparsity_out)(i)[0]; }
  for (i = 0; i < n_in; i++) arg[i] = in + off_in[i];
  for (i = 0; i < n_out; i++) res[i] = out + off_out[i];
  long long *lat = malloc(sizeof(long long) * N);
  long keep = K < N ? K : N, n_u = off_out[1], n_obs = off_out[2] - off_out[1];
  double *kept = malloc(sizeof(double) * keep * (n_u + n_obs));
  memcpy(in, rows, sizeof(double) * stride);
  for (k = 0; k < N; k++) {
    /* new measurement, controller state fed back from the previous sample */
    double obs_saved[16];
    memcpy(obs_saved, in + obs_at, sizeof(double) * obs_len);
    memcpy(in, rows + (k % K) * stride, sizeof(double) * stride);
    if (k > 0) memcpy(in + obs_at, obs_saved, sizeof(double) * obs_len);
    long long t0 = now_ns();
    STEP(arg, res, iw, w, 0);
    long long t1 = now_ns();
    lat[k] = t1 - t0;
    memcpy(in + obs_at, out + off_out[1], sizeof(double) * obs_len);
    if (k < keep) memcpy(kept + k * (n_u + n_obs), out, sizeof(double) * (n_u + n_obs));
  }
  FILE *fo = fopen(argv[2], "wb");
  fwrite(lat, sizeof(long long), N, fo);
  fwrite(kept, sizeof(double), keep * (n_u + n_obs), fo);
  fclose(fo);
  return 0;
}
