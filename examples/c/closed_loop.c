/* Scenario A1 closed entirely in C, no Python: the generated step (observer + law 44) as the
 * controller at 10 kHz with zero-order hold, the generated forward dynamics + RK4 as the plant
 * (eqs. 88-91: joint 3 held, tau1 = 1, friction of eq. 69). Same settings as
 * `python -m ftsm_fast simulate A1`.
 *
 *   make && ./closed_loop [duration_s] > a1.csv
 *
 * stdout: CSV t,q1,q2,q3,qd1,qd2,qd3,u1,u2 (one row per control sample);
 * stderr: the controller's median time per step. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "arm3.h"
#include "arm3_model.h"

#define M 3
#define N 2
#define PI 3.14159265358979323846

static double params[ARM3_N_PARAMS] = ARM3_PARAMS_DEFAULT;
/* law 44 gains in the order of ARM3_STEP_G_*: eps0 eps1 alpha1 k1 k2 gamma_p eta_p phi dd_mode */
static const double gains[ARM3_STEP_N_GAINS] = {2.0, 5.2, 2.9, 1.0, 0.4, 5.0 / 3.0, 1.0, 2.0, 0.0};

/* One CasADi call: arg/res pointer tables plus work arrays sized by <name>_work. */
typedef struct {
  const double **arg;
  double **res;
  casadi_int *iw;
  double *w;
} Work;

static Work work_new(int (*sizes)(casadi_int *, casadi_int *, casadi_int *, casadi_int *)) {
  casadi_int n_arg, n_res, n_iw, n_w;
  Work wk;
  sizes(&n_arg, &n_res, &n_iw, &n_w);
  wk.arg = malloc(sizeof(double *) * n_arg);
  wk.res = malloc(sizeof(double *) * n_res);
  wk.iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  wk.w = malloc(sizeof(double) * (n_w + 1));
  return wk;
}

static double sgn(double x) { return (double)((x > 0) - (x < 0)); }

/* Plant of eqs. 88-91: qdd = B^-1 ([u, 0] - n(q, [qd_a, 0]) - friction - tau1), qdd_3 = 0. */
static void accel(Work *fd, const double *q, const double *qd, const double *u, double tau1,
                  double *qdd) {
  double qd_used[M] = {qd[0], qd[1], 0.0}, torque[M];
  const double fs = params[ARM3_P_F_S], fdv = params[ARM3_P_F_D];
  for (int i = 0; i < M; i++) torque[i] = -(fdv * qd_used[i] + fs * sgn(qd_used[i]) + tau1);
  torque[0] += u[0];
  torque[1] += u[1];
  fd->arg[0] = q; fd->arg[1] = qd_used; fd->arg[2] = torque; fd->arg[3] = params;
  fd->res[0] = qdd;
  arm3_forward_dynamics(fd->arg, fd->res, fd->iw, fd->w, 0);
  qdd[2] = 0.0;
}

static long long now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  long long x = *(const long long *)a, y = *(const long long *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  const double rate = 10000.0, dt = 1.0 / rate, duration = argc > 1 ? atof(argv[1]) : 10.0;
  const long steps = lround(duration * rate);
  double q[M] = {0.5, 0.0, 0.0}, qd[M] = {0.0, 0.0, 0.0};
  double obs[2 * N] = {1.0, 1.0, 0.0, 0.0}; /* z(0) = qd(0) + delta(0), delta(0) = [1, 1] */
  double e0[N], q_ref[N], qd_ref[N], qdd_ref[N], t_in, dt_in = dt;
  double u[N], obs_next[2 * N], diag[5 * N], fault;
  Work st = work_new(arm3_step_work), fd = work_new(arm3_forward_dynamics_work);
  long long *lat = malloc(sizeof(long long) * (steps > 0 ? steps : 1));
  for (int i = 0; i < N; i++) e0[i] = q[i] - sin(0.0); /* e(0) = q(0) - q_d(0) */
  st.arg[0] = &t_in; st.arg[1] = q; st.arg[2] = qd; st.arg[3] = obs; st.arg[4] = q_ref;
  st.arg[5] = qd_ref; st.arg[6] = qdd_ref; st.arg[7] = e0; st.arg[8] = gains;
  st.arg[9] = params; st.arg[10] = &dt_in;
  st.res[0] = u; st.res[1] = obs_next; st.res[2] = diag; st.res[3] = &fault;
  printf("t,q1,q2,q3,qd1,qd2,qd3,u1,u2\n");
  for (long k = 0; k < steps; k++) {
    const double t = k * dt, w = 2.0 * PI;
    for (int i = 0; i < N; i++) { /* q_d = [sin 2 pi t, sin 2 pi t] */
      q_ref[i] = sin(w * t);
      qd_ref[i] = w * cos(w * t);
      qdd_ref[i] = -w * w * sin(w * t);
    }
    t_in = t;
    long long t0 = now_ns();
    arm3_step(st.arg, st.res, st.iw, st.w, 0);
    lat[k] = now_ns() - t0;
    if (fault != 0.0) {
      fprintf(stderr, "controller fault %g at t = %g\n", fault, t);
      return 1;
    }
    printf("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, q[0], q[1], q[2], qd[0],
           qd[1], qd[2], u[0], u[1]);
    memcpy(obs, obs_next, sizeof obs);
    /* RK4 over one sample, u held; tau1 = 1 */
    double k1q[M], k1v[M], k2q[M], k2v[M], k3q[M], k3v[M], k4q[M], k4v[M], qs[M], vs[M];
    accel(&fd, q, qd, u, 1.0, k1v);
    for (int i = 0; i < M; i++) { k1q[i] = qd[i]; qs[i] = q[i] + 0.5 * dt * k1q[i]; vs[i] = qd[i] + 0.5 * dt * k1v[i]; }
    accel(&fd, qs, vs, u, 1.0, k2v);
    for (int i = 0; i < M; i++) { k2q[i] = vs[i]; qs[i] = q[i] + 0.5 * dt * k2q[i]; vs[i] = qd[i] + 0.5 * dt * k2v[i]; }
    accel(&fd, qs, vs, u, 1.0, k3v);
    for (int i = 0; i < M; i++) { k3q[i] = vs[i]; qs[i] = q[i] + dt * k3q[i]; vs[i] = qd[i] + dt * k3v[i]; }
    accel(&fd, qs, vs, u, 1.0, k4v);
    for (int i = 0; i < M; i++) {
      k4q[i] = vs[i];
      q[i] += dt / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
      qd[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
    }
  }
  if (steps > 0) {
    qsort(lat, steps, sizeof(long long), cmp);
    fprintf(stderr, "controller step: median %lld ns over %ld samples\n", lat[steps / 2], steps);
  }
  return 0;
}
