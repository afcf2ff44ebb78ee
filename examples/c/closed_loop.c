/* A scenario closed entirely in C, no Python: the generated step (observer + law 44) as the
 * controller at 10 kHz with zero-order hold, the generated forward dynamics + RK4 as the plant
 * (eqs. 88-91: the passive joints held, the load tau1 and the friction of eq. 69), both as their
 * lumped twins, the parameters lumped once at the start. Same settings
 * as `python -m ftsm_fast simulate A1` (arm3, the default) or `simulate track --model NAME
 * --controller step` for any other model with no passive joint (with a braked one add
 * `--plant paper`: track's own default is then the locked plant and step_locked). Sizes, default parameters and gains (the
 * controller registry's) and the scenario's constants all come from the generated
 * <model>_model.h; MODEL, MODEL_UP and SCENARIO pick them at compile time (see the Makefile).
 *
 *   make && ./closed_loop [duration_s] > a1.csv
 *   make MODEL=ur5 && ./closed_loop 4 > ur5.csv
 *
 * duration_s: seconds to simulate, 0 < duration_s <= 600 (default 10).
 * stdout: CSV t,q1..qM,qd1..qdM,u1..uN (one row per control sample);
 * stderr: the controller's median time per step. Exit status 2 on a bad argument, 1 on a
 * controller fault or an allocation failure. */
#define _POSIX_C_SOURCE 199309L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef MODEL
#define MODEL arm3
#define MODEL_UP ARM3
#endif
#ifndef SCENARIO
#define SCENARIO A1
#endif
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define STR_(x) #x
#define STR(x) STR_(x)
#define UP(name) CAT(MODEL_UP, CAT(_, name))                  /* ARM3_M */
#define FN(name) CAT(MODEL, CAT(_, name))                     /* arm3_step */
#define SC(name) UP(CAT(SCENARIO_, CAT(SCENARIO, CAT(_, name)))) /* ARM3_SCENARIO_A1_Q0 */

#include STR(MODEL.h)
#include STR(CAT(MODEL, _model).h)

#define M UP(M)
#define N UP(N)
#define MAX_DURATION 600.0

static const int ACTIVE[N] = UP(ACTIVE);
static const double PARAMS[UP(N_PARAMS)] = UP(PARAMS_DEFAULT);
/* the parameter-only part of every kernel, computed once from PARAMS by <model>_lumped: the
 * step and the forward dynamics below are the lumped twins, which read it in place of PARAMS */
static double LUMPED[UP(LUMPED_LEN_OUT)];
static const double GAINS[UP(STEP_N_GAINS)] = UP(STEP_GAINS_DEFAULT);
static const double Q0[M] = SC(Q0), QD0[M] = SC(QD0);
static const double AMP[N] = SC(AMP), OMEGA[N] = SC(OMEGA);
static const double PHASE[N] = SC(PHASE), OFFSET[N] = SC(OFFSET);
static const double TAU[3] = SC(TAU), DELTA0[N] = SC(DELTA0);

/* One CasADi call: arg/res pointer tables plus work arrays sized by <name>_work. */
typedef struct {
  const double **arg;
  double **res;
  casadi_int *iw;
  double *w;
} Work;

static int work_new(Work *wk, int (*sizes)(casadi_int *, casadi_int *, casadi_int *, casadi_int *)) {
  casadi_int n_arg, n_res, n_iw, n_w;
  if (sizes(&n_arg, &n_res, &n_iw, &n_w)) return 1;
  wk->arg = malloc(sizeof(double *) * n_arg);
  wk->res = malloc(sizeof(double *) * n_res);
  wk->iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  wk->w = malloc(sizeof(double) * (n_w + 1));
  return !wk->arg || !wk->res || !wk->iw || !wk->w;
}

static void work_free(Work *wk) {
  free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
}

static double sgn(double x) { return (double)((x > 0) - (x < 0)); }

static int is_active(int j) {
  for (int a = 0; a < N; a++)
    if (ACTIVE[a] == j) return 1;
  return 0;
}

/* Plant of eqs. 88-91: qdd = B^-1 (u_a - n(q, [qd_a, 0]) - friction - tau1), passive qdd = 0. */
static void accel(Work *fd, const double *q, const double *qd, const double *u, double tau1,
                  double *qdd) {
  double qd_used[M], torque[M];
  const double fs = PARAMS[UP(P_F_S)], fdv = PARAMS[UP(P_F_D)];
  for (int i = 0; i < M; i++) {
    qd_used[i] = is_active(i) ? qd[i] : 0.0;
    torque[i] = -(fdv * qd_used[i] + fs * sgn(qd_used[i]) + tau1);
  }
  for (int a = 0; a < N; a++) torque[ACTIVE[a]] += u[a];
  fd->arg[0] = q; fd->arg[1] = qd_used; fd->arg[2] = torque; fd->arg[3] = LUMPED;
  fd->res[0] = qdd;
  FN(forward_dynamics_lumped)(fd->arg, fd->res, fd->iw, fd->w, 0);
  for (int i = 0; i < M; i++)
    if (!is_active(i)) qdd[i] = 0.0;
}

static double load(double t) { return TAU[0] * cos(TAU[1] * t) + TAU[2]; }

static long long now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  long long x = *(const long long *)a, y = *(const long long *)b;
  return (x > y) - (x < y);
}

/* The duration argument, or -1 with a message on stderr. */
static double parse_duration(int argc, char **argv) {
  if (argc > 2) {
    fprintf(stderr, "usage: %s [duration_s]\n", argv[0]);
    return -1.0;
  }
  if (argc < 2) return 10.0;
  char *end;
  errno = 0;
  double d = strtod(argv[1], &end);
  if (end == argv[1] || *end != '\0' || errno || !isfinite(d) || !(d > 0.0) ||
      d > MAX_DURATION) {
    fprintf(stderr, "error: duration_s must be a number in (0, %g], got '%s'\n", MAX_DURATION,
            argv[1]);
    return -1.0;
  }
  return d;
}

int main(int argc, char **argv) {
  const double rate = 10000.0, dt = 1.0 / rate, duration = parse_duration(argc, argv);
  if (duration < 0.0) return 2;
  const long steps = lround(duration * rate);
  if (steps < 1) {
    fprintf(stderr, "error: duration_s is shorter than one sample (%g s)\n", dt);
    return 2;
  }
  double q[M], qd[M], state[UP(STEP_LEN_STATE)], e0[N], q_ref[N], qd_ref[N], qdd_ref[N], t_in;
  double dt_in = dt, u[UP(STEP_LEN_U)], state_next[UP(STEP_LEN_STATE_NEXT)];
  double diag[UP(STEP_LEN_DIAG)], fault;
  Work st = {0}, fd = {0}, lp = {0};
  long long *lat = malloc(sizeof(long long) * steps);
  int status = 0;
  if (work_new(&st, FN(step_lumped_work)) | work_new(&fd, FN(forward_dynamics_lumped_work)) |
      work_new(&lp, FN(lumped_work)) || !lat) {
    fprintf(stderr, "error: out of memory\n");
    status = 1;
    goto done;
  }
  lp.arg[0] = PARAMS;
  lp.res[0] = LUMPED;
  FN(lumped)(lp.arg, lp.res, lp.iw, lp.w, 0);
  memcpy(q, Q0, sizeof q);
  memcpy(qd, QD0, sizeof qd);
  for (int a = 0; a < N; a++) {
    e0[a] = q[ACTIVE[a]] - (AMP[a] * sin(PHASE[a]) + OFFSET[a]); /* e(0) = q(0) - q_d(0) */
    state[a] = qd[ACTIVE[a]] + DELTA0[a];                        /* z(0) = qd(0) + delta(0) */
    state[N + a] = 0.0;
  }
  st.arg[0] = &t_in; st.arg[1] = q; st.arg[2] = qd; st.arg[3] = state; st.arg[4] = q_ref;
  st.arg[5] = qd_ref; st.arg[6] = qdd_ref; st.arg[7] = e0; st.arg[8] = GAINS;
  st.arg[9] = LUMPED; st.arg[10] = &dt_in;
  st.res[0] = u; st.res[1] = state_next; st.res[2] = diag; st.res[3] = &fault;
  printf("t");
  for (int i = 0; i < M; i++) printf(",q%d", i + 1);
  for (int i = 0; i < M; i++) printf(",qd%d", i + 1);
  for (int a = 0; a < N; a++) printf(",u%d", ACTIVE[a] + 1);
  printf("\n");
  for (long k = 0; k < steps; k++) {
    const double t = k * dt;
    for (int a = 0; a < N; a++) {
      const double arg = OMEGA[a] * t + PHASE[a];
      q_ref[a] = AMP[a] * sin(arg) + OFFSET[a];
      qd_ref[a] = AMP[a] * OMEGA[a] * cos(arg);
      qdd_ref[a] = -AMP[a] * OMEGA[a] * OMEGA[a] * sin(arg);
    }
    t_in = t;
    long long t0 = now_ns();
    FN(step_lumped)(st.arg, st.res, st.iw, st.w, 0);
    lat[k] = now_ns() - t0;
    if (fault != 0.0) {
      fprintf(stderr, "controller fault %g at t = %g\n", fault, t);
      status = 1;
      goto done;
    }
    printf("%.17g", t);
    for (int i = 0; i < M; i++) printf(",%.17g", q[i]);
    for (int i = 0; i < M; i++) printf(",%.17g", qd[i]);
    for (int a = 0; a < N; a++) printf(",%.17g", u[a]);
    printf("\n");
    memcpy(state, state_next, sizeof state);
    /* RK4 over one sample, u held */
    double k1q[M], k1v[M], k2q[M], k2v[M], k3q[M], k3v[M], k4q[M], k4v[M], qs[M], vs[M];
    accel(&fd, q, qd, u, load(t), k1v);
    for (int i = 0; i < M; i++) { k1q[i] = qd[i]; qs[i] = q[i] + 0.5 * dt * k1q[i]; vs[i] = qd[i] + 0.5 * dt * k1v[i]; }
    accel(&fd, qs, vs, u, load(t + 0.5 * dt), k2v);
    for (int i = 0; i < M; i++) { k2q[i] = vs[i]; qs[i] = q[i] + 0.5 * dt * k2q[i]; vs[i] = qd[i] + 0.5 * dt * k2v[i]; }
    accel(&fd, qs, vs, u, load(t + 0.5 * dt), k3v);
    for (int i = 0; i < M; i++) { k3q[i] = vs[i]; qs[i] = q[i] + dt * k3q[i]; vs[i] = qd[i] + dt * k3v[i]; }
    accel(&fd, qs, vs, u, load(t + dt), k4v);
    for (int i = 0; i < M; i++) {
      k4q[i] = vs[i];
      q[i] += dt / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
      qd[i] += dt / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
    }
  }
  qsort(lat, steps, sizeof(long long), cmp);
  fprintf(stderr, "controller step: median %lld ns over %ld samples\n", lat[steps / 2], steps);
done:
  work_free(&st);
  work_free(&fd);
  work_free(&lp);
  free(lat);
  return status;
}
