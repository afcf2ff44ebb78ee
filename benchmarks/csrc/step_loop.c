/* Times the generated C step (CasADi codegen) in a C loop: the observer state is fed back, the
 * measured inputs come from a recorded closed-loop run. Usage: step_loop IN OUT N
 * IN: doubles [K, stride, then K rows of the step's flat inputs]; OUT: N latencies (ns, int64)
 * followed by the u and state_next of the first min(K, N) samples. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "arm3.h"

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
  casadi_int sz_arg, sz_res, sz_iw, sz_w, n_in = arm3_step_n_in(), n_out = arm3_step_n_out();
  arm3_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double **arg = malloc(sizeof(double *) * sz_arg);
  double **res = malloc(sizeof(double *) * sz_res);
  casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  double *w = malloc(sizeof(double) * (sz_w + 1));
  double in[128], out[64];
  long off_in[32], off_out[16], pos = 0, obs_at = -1, obs_len = 0;
  for (i = 0; i < n_in; i++) {
    off_in[i] = pos;
    if (strcmp(arm3_step_name_in(i), "state") == 0) { obs_at = pos; obs_len = arm3_step_sparsity_in(i)[0]; }
    pos += arm3_step_sparsity_in(i)[0];
  }
  for (i = 0, pos = 0; i < n_out; i++) { off_out[i] = pos; pos += arm3_step_sparsity_out(i)[0]; }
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
    arm3_step(arg, res, iw, w, 0);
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
