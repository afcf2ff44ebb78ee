/* A generated controller step as a MuJoCo engine plugin: an actuator plugin whose instance
 * drives the model's active joints with the observer + sliding-mode law of one step kernel.
 *
 * Model-independent: compiled by ftsm_fast.embed.mujoco_plugin with -DMODEL=<model>, it includes the
 * model's generated C (MODEL.c, entry points static: only the kernels used survive) and
 * ftsm_plugin_config.h (sizes, defaults and the range checks of every law, as data). Each law
 * of the build is one plugin, `ftsm_fast.<model>.<controller>`, registered when the library
 * is loaded (mj_loadPluginLibrary, or simulate's plugin folder).
 *
 * Control: one sample every 1/rate seconds (config `rate`, default 1/timestep), the command held
 * in between (zero-order hold); 1/rate must be a whole number of time steps. Sample 0 is taken at
 * the first evaluation of the actuators after a reset (the first mj_forward or mj_step: set the
 * state before it), the next one at the first evaluation of a step once the time has reached the
 * next sample instant (the `advance` callback, at the end of each mj_step, marks it due, half a
 * time step's tolerance): the state and userdata the caller set before that step, never an
 * integrator's intermediate stage. Sample k is the instant t0 + k / rate nearest the time it is
 * taken at (a step without actuation skips samples rather than lagging behind). The step runs
 * on the lumped vector of the
 * config's `params`, computed once at instantiation. Sample 0 also sets e(0) = q(0) - q_d(0) and
 * z(0) = qd(0) + delta0 of the tracked joints (the rest of the controller state 0), and the time
 * origin: the step's t and the reference's time are k / rate. Time since the run started is the
 * one clock: a time set back (mj_setState, d->time written) without a reset to before the last
 * sample restarts the run there (sample 0 again), and a sample 0 whose state or reference is not
 * finite is not taken as the start (u = 0, fault 1; the next evaluation tries again), so e(0)
 * and z(0) are never NaN.
 *
 * State (plugin_state, so mj_resetData restarts the controller and mj_getState/mj_setState carry
 * it): [started, sample due, k (the last sample's index), time origin, fault, u (n), e0 (r),
 * controller state (s), diagnostics (d)]. Everything else an instance holds (plugin_data) is its
 * configuration, made from the model alone, so mj_copyData needs no copy callback. A controller fault is never an error: the kernel's safe outputs (u = 0, state
 * held) and the fault code in the state.
 *
 * Bad config is refused when the mjData is made (init returns -1 after mju_warning names the
 * plugin, key and value): MuJoCo then reports "plugin->init failed". */
#define _POSIX_C_SOURCE 200809L /* strtok_r */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STR_(x) #x
#define STR(x) STR_(x)
#pragma GCC diagnostic push /* CasADi's file: unused kernels and parameters are not ours */
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-const-variable"
#define CASADI_SYMBOL_EXPORT static
#include STR(MODEL.c)
#pragma GCC diagnostic pop

#include <mujoco/mujoco.h>

typedef int (*StepFn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*WorkFn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

/* One law: its kernel (the lumped twin) and what checking and starting it needs. */
typedef struct {
  const char *name; /* the plugin's name */
  StepFn step;
  WorkFn work;
  const casadi_int *(*sparsity_out)(casadi_int); /* the kernel's outputs: u must have FT_N */
  int r, s, d, g;   /* tracked joints, state, diagnostics, gains */
  int z;            /* offset of the observer state z in the state; -1: none */
  const int *tracked;
  const double *gains; /* the registry's defaults */
  const char *const *gain_names;
  const double *low, *high;
  const int *high_ref; /* the gain that is the upper bound; -1: `high` */
  const unsigned char *low_open, *high_open, *integer;
} Law;

#include "ftsm_plugin_config.h" /* FT_M, FT_N, FT_P, FT_L, FT_MAX_*, LAWS, ... */

enum { ST_STARTED, ST_DUE, ST_K, ST_T0, ST_FAULT, ST_U };
enum { REF_SINE, REF_USERDATA };

typedef struct {
  const Law *law;
  double dt, gains[FT_MAX_G], params[FT_P], lumped[FT_L], delta0[FT_M];
  double ref[4][FT_M]; /* amplitude, omega, phase, offset of each tracked joint */
  int reference;
  int qadr[FT_M], dofadr[FT_M], locked[FT_M]; /* locked: held at fixed[j], velocity 0 */
  double fixed[FT_M];
  int *force_index; /* per actuator: the entry of u it applies, -1: not ours */
  double *gear;     /* per actuator: its gear (u is a joint torque) */
  double t, q[FT_M], qd[FT_M], qr[FT_M], qdr[FT_M], qddr[FT_M], u[FT_N];
  double state_next[FT_MAX_S], fault;
  const casadi_real *arg[FT_MAX_ARG];
  casadi_real *res[FT_MAX_RES];
  casadi_int *iw;
  casadi_real *w;
} Instance;

static const Law *law_of(const mjModel *m, int instance) {
  const mjpPlugin *p = mjp_getPluginAtSlot(m->plugin[instance]);
  for (int i = 0; p && i < N_LAWS; i++)
    if (strcmp(p->name, LAWS[i].name) == 0) return &LAWS[i];
  return NULL;
}

static int state_size(const Law *law) { return ST_U + FT_N + law->r + law->s + law->d; }

static int nstate(const mjModel *m, int instance) {
  const Law *law = law_of(m, instance);
  return law ? state_size(law) : 0;
}

static int refuse(const Law *law, const char *key, const char *value, const char *why) {
  mju_warning("%s: config %s = '%.60s': %s", law->name, key, value ? value : "", why);
  return -1;
}

/* Config `key` as `count` finite numbers into out (one number stands for all when `one` is set);
 * absent or empty: out keeps its defaults. 0, or -1 refused. */
static int numbers(const mjModel *m, int instance, const Law *law, const char *key, int count,
                   int one, double *out) {
  const char *text = mj_getPluginConfig(m, instance, key);
  if (!text || !*text) return 0;
  double v[FT_MAX_LIST];
  int k = 0;
  const char *p = text;
  char *end;
  while (1) {
    while (*p == ' ' || *p == '\t' || *p == '\n') p++;
    if (!*p) break;
    if (k == FT_MAX_LIST) return refuse(law, key, text, "too many numbers");
    v[k] = strtod(p, &end);
    if (end == p || !isfinite(v[k])) return refuse(law, key, text, "not a list of finite numbers");
    if (*end && *end != ' ' && *end != '\t' && *end != '\n')
      return refuse(law, key, text, "not a list of finite numbers");
    k++;
    p = end;
  }
  if (k == count || (one && k == 1)) {
    for (int i = 0; i < count; i++) out[i] = v[k == 1 ? 0 : i];
    return 0;
  }
  char why[96];
  snprintf(why, sizeof why, "expected %d numbers%s, got %d", count, one ? " (or one)" : "", k);
  return refuse(law, key, text, why);
}

/* Each gain in the registry's range (the law's conditions), named when it is not. */
static int check_gains(const Law *law, const double *g, const char *text) {
  for (int i = 0; i < law->g; i++) {
    double x = g[i], lo = law->low[i], hi = law->high_ref[i] >= 0 ? g[law->high_ref[i]] : law->high[i];
    int bad = (law->low_open[i] ? !(x > lo) : !(x >= lo)) || (law->high_open[i] ? !(x < hi) : !(x <= hi));
    if (!bad && law->integer[i]) bad = x != floor(x);
    if (bad) {
      char why[160];
      snprintf(why, sizeof why, "gain %s = %g is outside %s%g, %g%s%s", law->gain_names[i], x,
               law->low_open[i] ? "(" : "[", lo, hi, law->high_open[i] ? ")" : "]",
               law->integer[i] ? " (an integer)" : "");
      return refuse(law, "gains", text, why);
    }
  }
  return 0;
}

/* Config `joints`: FT_M tokens, the MJCF joint (hinge or slide) of each model joint or a number,
 * the position a locked joint is held at. Default: joint1 ... jointM. */
static int map_joints(const mjModel *m, int instance, Instance *s) {
  const char *text = mj_getPluginConfig(m, instance, "joints");
  char buf[1024], name[32];
  const char *p = text && *text ? text : "";
  if (strlen(p) >= sizeof buf) return refuse(s->law, "joints", text, "too long");
  snprintf(buf, sizeof buf, "%s", p);
  char *save = NULL, *tok = strtok_r(buf, " \t\n", &save);
  for (int j = 0; j < FT_M; j++, tok = tok ? strtok_r(NULL, " \t\n", &save) : NULL) {
    const char *name_j = tok;
    if (!*p) {
      snprintf(name, sizeof name, "joint%d", j + 1);
      name_j = name;
    } else if (!tok) {
      return refuse(s->law, "joints", text, "fewer names than the model has joints");
    }
    char *end;
    double x = strtod(name_j, &end);
    if (end != name_j && !*end) {
      if (!isfinite(x)) return refuse(s->law, "joints", text, "a locked joint's position is not finite");
      s->locked[j] = 1;
      s->fixed[j] = x;
      continue;
    }
    int id = mj_name2id(m, mjOBJ_JOINT, name_j);
    if (id < 0) {
      char why[128];
      snprintf(why, sizeof why, "the model has no joint '%.80s'", name_j);
      return refuse(s->law, "joints", text, why);
    }
    if (m->jnt_type[id] != mjJNT_HINGE && m->jnt_type[id] != mjJNT_SLIDE)
      return refuse(s->law, "joints", text, "a joint is neither hinge nor slide");
    s->qadr[j] = m->jnt_qposadr[id];
    s->dofadr[j] = m->jnt_dofadr[id];
    for (int k = 0; k < j; k++)
      if (!s->locked[k] && s->qadr[k] == s->qadr[j])
        return refuse(s->law, "joints", text, "a joint is named twice");
  }
  if (*p && tok) return refuse(s->law, "joints", text, "more names than the model has joints");
  return 0;
}

/* Every actuator of this instance acts on the MJCF joint of one active model joint, each active
 * joint has exactly one. */
static int map_actuators(const mjModel *m, int instance, Instance *s) {
  int count[FT_N] = {0};
  for (int i = 0; i < m->nactuator; i++) {
    s->force_index[i] = -1;
    if (m->actuator_plugin[i] != instance) continue;
    int found = -1;
    if (m->actuator_trntype[i] == mjTRN_JOINT && m->actuator_outnum[i] == 1) {
      int id = m->actuator_trnid[2 * i];
      for (int k = 0; k < FT_N; k++) {
        int j = ACTIVE[k];
        if (!s->locked[j] && s->qadr[j] == m->jnt_qposadr[id]) found = k;
      }
    }
    int out = m->actuator_outadr[i]; /* gear and force are per force output */
    if (found < 0 || m->actuator_gear[6 * out] == 0.0) {
      const char *name = mj_id2name(m, mjOBJ_ACTUATOR, i);
      mju_warning("%s: actuator %d (%s) acts on no active joint of the model (a joint transmission"
                  " to one of them, one output, gear != 0, is needed)", s->law->name, i,
                  name ? name : "unnamed");
      return -1;
    }
    s->force_index[i] = found;
    s->gear[i] = m->actuator_gear[6 * out];
    count[found]++;
  }
  for (int k = 0; k < FT_N; k++)
    if (count[k] != 1) {
      mju_warning("%s: active joint %d has %d actuators of this plugin instance (one is needed)",
                  s->law->name, ACTIVE[k] + 1, count[k]);
      return -1;
    }
  return 0;
}

/* Each model parameter of its kind (the manifest's: > 0, >= 0 or any finite value). */
static int check_params(const Law *law, const double *p, const char *text) {
  for (int i = 0; i < FT_P; i++)
    if ((PARAM_KIND[i] == 1 && !(p[i] > 0)) || (PARAM_KIND[i] == 2 && !(p[i] >= 0))) {
      char why[128];
      snprintf(why, sizeof why, "parameter %s = %g must be %s", PARAM_NAMES[i], p[i],
               PARAM_KIND[i] == 1 ? "> 0" : ">= 0");
      return refuse(law, "params", text, why);
    }
  return 0;
}

static int configure(const mjModel *m, int instance, Instance *s) {
  const Law *law = s->law;
  char text[32];
  double rate = m->opt.timestep > 0 ? 1.0 / m->opt.timestep : 0.0;
  if (numbers(m, instance, law, "rate", 1, 0, &rate)) return -1;
  snprintf(text, sizeof text, "%g", rate);
  if (!(rate > 0) || !(1.0 / rate >= m->opt.timestep * (1 - 1e-9)))
    return refuse(law, "rate", text, "the sample rate must be > 0 and at most 1/timestep (Hz)");
  s->dt = 1.0 / rate;
  double steps = s->dt / m->opt.timestep;
  if (fabs(steps - round(steps)) > 1e-9 * steps)
    return refuse(law, "rate", text, "1/rate must be a whole number of time steps");
  memcpy(s->gains, law->gains, sizeof(double) * law->g);
  if (numbers(m, instance, law, "gains", law->g, 0, s->gains)) return -1;
  if (check_gains(law, s->gains, mj_getPluginConfig(m, instance, "gains"))) return -1;
  memcpy(s->params, PARAMS_DEFAULT, sizeof s->params);
  if (numbers(m, instance, law, "params", FT_P, 0, s->params) ||
      check_params(law, s->params, mj_getPluginConfig(m, instance, "params")))
    return -1;
  for (int i = 0; i < law->r; i++) s->delta0[i] = 1.0;
  if (numbers(m, instance, law, "delta0", law->r, 1, s->delta0)) return -1;
  static const char *const sine[4] = {"amplitude", "omega", "phase", "offset"};
  for (int k = 0; k < 4; k++) {
    for (int i = 0; i < law->r; i++) s->ref[k][i] = 0.0;
    if (numbers(m, instance, law, sine[k], law->r, 1, s->ref[k])) return -1;
  }
  const char *ref = mj_getPluginConfig(m, instance, "reference");
  s->reference = REF_SINE;
  if (ref && *ref && strcmp(ref, "sine") != 0) {
    if (strcmp(ref, "userdata") != 0)
      return refuse(law, "reference", ref, "one of 'sine' (default) and 'userdata'");
    s->reference = REF_USERDATA;
    if (m->nuserdata < 3 * law->r) {
      char why[96];
      snprintf(why, sizeof why, "needs <size nuserdata=\"%d\"/> or more (q_d, qd_d, qdd_d)",
               3 * law->r);
      return refuse(law, "reference", ref, why);
    }
  }
  if (map_joints(m, instance, s) || map_actuators(m, instance, s)) return -1;
  /* the lumped vector of the parameters, once */
  const casadi_real *arg[FT_MAX_ARG] = {s->params};
  casadi_real *res[FT_MAX_RES] = {s->lumped};
  if (LUMP(arg, res, s->iw, s->w, 0)) return refuse(law, "params", "", "the lumped kernel failed");
  return 0;
}

static void destroy(mjData *d, int instance) {
  Instance *s = (Instance *)d->plugin_data[instance];
  if (s) {
    free(s->force_index); free(s->gear); free(s->iw); free(s->w); free(s);
  }
  d->plugin_data[instance] = 0;
}

/* Entries of a CasADi sparsity ({nrow, ncol, 1}: CasADi's compact form of a dense pattern). */
static casadi_int nnz(const casadi_int *sp) { return sp[2] ? sp[0] * sp[1] : sp[2 + sp[1]]; }

static Instance *allocate(const mjModel *m, const Law *law) {
  casadi_int n_arg, n_res, n_iw, n_w, l_arg, l_res, l_iw, l_w;
  if (law->work(&n_arg, &n_res, &n_iw, &n_w) || LUMP_WORK(&l_arg, &l_res, &l_iw, &l_w) ||
      n_arg > FT_MAX_ARG || n_res > FT_MAX_RES || l_arg > FT_MAX_ARG || l_res > FT_MAX_RES ||
      nnz(law->sparsity_out(0)) != FT_N)
    return NULL;
  Instance *s = calloc(1, sizeof *s);
  if (!s) return NULL;
  s->law = law;
  s->iw = calloc((size_t)(n_iw > l_iw ? n_iw : l_iw) + 1, sizeof *s->iw);
  s->w = calloc((size_t)(n_w > l_w ? n_w : l_w) + 1, sizeof *s->w);
  s->force_index = calloc((size_t)m->nactuator + 1, sizeof *s->force_index);
  s->gear = calloc((size_t)m->nactuator + 1, sizeof *s->gear);
  if (!s->iw || !s->w || !s->force_index || !s->gear) {
    free(s->iw); free(s->w); free(s->force_index); free(s->gear); free(s);
    return NULL;
  }
  return s;
}

static int init(const mjModel *m, mjData *d, int instance) {
  const Law *law = law_of(m, instance);
  if (!law) return -1;
  Instance *s = allocate(m, law);
  if (!s) {
    mju_warning("%s: out of memory (or the kernel's work sizes are unavailable)", law->name);
    return -1;
  }
  d->plugin_data[instance] = (uintptr_t)s;
  if (configure(m, instance, s)) {
    destroy(d, instance);
    return -1;
  }
  return 0;
}

static void reset(const mjModel *m, mjtNum *plugin_state, void *plugin_data, int instance) {
  (void)plugin_data;
  const Law *law = law_of(m, instance);
  if (law) memset(plugin_state, 0, sizeof(mjtNum) * (size_t)state_size(law));
}

static void run_step(Instance *s, double *st) {
  const Law *law = s->law;
  double *u = st + ST_U, *e0 = u + FT_N, *c = e0 + law->r, *diag = c + law->s;
  s->arg[0] = &s->t; s->arg[1] = s->q; s->arg[2] = s->qd; s->arg[3] = c;
  s->arg[4] = s->qr; s->arg[5] = s->qdr; s->arg[6] = s->qddr; s->arg[7] = e0;
  s->arg[8] = s->gains; s->arg[9] = s->lumped; s->arg[10] = &s->dt;
  s->res[0] = u; s->res[1] = s->state_next; s->res[2] = diag; s->res[3] = &s->fault;
  if (law->step(s->arg, s->res, s->iw, s->w, 0)) s->fault = FT_FAULT_NONFINITE_OUTPUT;
  memcpy(c, s->state_next, sizeof(double) * (size_t)law->s);
  st[ST_FAULT] = s->fault;
}

/* One control sample from d's state (see the file's comment). */
static void sample(const mjModel *m, mjData *d, Instance *s, mjtNum *st) {
  const Law *law = s->law;
  for (int j = 0; j < FT_M; j++) {
    s->q[j] = s->locked[j] ? s->fixed[j] : d->qpos[s->qadr[j]];
    s->qd[j] = s->locked[j] ? 0.0 : d->qvel[s->dofadr[j]];
  }
  int first = !st[ST_STARTED];
  if (first) {
    st[ST_STARTED] = 1.0;
    st[ST_T0] = d->time;
  }
  int finite = 1;
  st[ST_K] = first ? 0.0 : round((d->time - st[ST_T0]) / s->dt);
  s->t = st[ST_K] * s->dt;
  if (s->reference == REF_USERDATA) {
    for (int i = 0; i < law->r; i++) {
      s->qr[i] = d->userdata[i];
      s->qdr[i] = d->userdata[law->r + i];
      s->qddr[i] = d->userdata[2 * law->r + i];
    }
  } else {
    for (int i = 0; i < law->r; i++) { /* q_d = a sin(w t + phase) + offset */
      double a = s->ref[0][i], w = s->ref[1][i], arg = w * s->t + s->ref[2][i], sn = sin(arg);
      s->qr[i] = a * sn + s->ref[3][i];
      s->qdr[i] = a * w * cos(arg);
      s->qddr[i] = -a * w * w * sn;
    }
  }
  for (int j = 0; j < FT_M; j++) finite &= isfinite(s->q[j]) && isfinite(s->qd[j]);
  for (int i = 0; i < law->r; i++)
    finite &= isfinite(s->qr[i]) && isfinite(s->qdr[i]) && isfinite(s->qddr[i]);
  if (first && !finite) { /* not the start: e(0), z(0) would be NaN for the whole run */
    st[ST_STARTED] = 0.0;
    st[ST_FAULT] = FT_FAULT_NONFINITE_INPUT;
    for (int i = 0; i < FT_N; i++) st[ST_U + i] = 0.0;
    return;
  }
  if (first) { /* e(0), z(0) = qd(0) + delta0; the rest of the state 0 */
    double *e0 = st + ST_U + FT_N, *c = e0 + law->r;
    for (int i = 0; i < law->r; i++) e0[i] = s->q[law->tracked[i]] - s->qr[i];
    for (int i = 0; i < law->s; i++) c[i] = 0.0;
    if (law->z >= 0)
      for (int i = 0; i < law->r; i++) c[law->z + i] = s->qd[law->tracked[i]] + s->delta0[i];
  }
  run_step(s, st);
  st[ST_DUE] = 0.0;
  (void)m;
}

static void compute(const mjModel *m, mjData *d, int instance, int capability_bit) {
  Instance *s = (Instance *)d->plugin_data[instance];
  if (!s || !(capability_bit & mjPLUGIN_ACTUATOR)) return;
  mjtNum *st = d->plugin_state + m->plugin_stateadr[instance];
  if (st[ST_STARTED] && d->time + 0.5 * m->opt.timestep < st[ST_T0] + st[ST_K] * s->dt)
    st[ST_STARTED] = 0.0; /* the time went back before the last sample: a new run from here */
  if (!st[ST_STARTED] || st[ST_DUE]) sample(m, d, s, st);
  for (int i = 0; i < m->nactuator; i++)
    if (s->force_index[i] >= 0)
      d->actuator_force[m->actuator_outadr[i]] = st[ST_U + s->force_index[i]] / s->gear[i];
}

static void advance(const mjModel *m, mjData *d, int instance) {
  Instance *s = (Instance *)d->plugin_data[instance];
  mjtNum *st = d->plugin_state + m->plugin_stateadr[instance];
  /* the next sample is due when this step's time reaches it (half a step's tolerance) */
  if (s && st[ST_STARTED] &&
      d->time + 0.5 * m->opt.timestep >= st[ST_T0] + (st[ST_K] + 1.0) * s->dt)
    st[ST_DUE] = 1.0;
}

static const char *const ATTRIBUTES[] = {"gains", "rate", "params", "delta0", "reference",
                                         "amplitude", "omega", "phase", "offset", "joints"};

/* A name registered already (another build of this model loaded earlier in the process) keeps
 * its first library: MuJoCo refuses a second registration of a name with a fatal error. */
mjPLUGIN_LIB_INIT(ftsm_fast_plugins) {
  for (int i = 0; i < N_LAWS; i++) {
    int slot;
    if (mjp_getPlugin(LAWS[i].name, &slot)) {
      mju_warning("%s is registered already, by a library loaded earlier: that one stays in use",
                  LAWS[i].name);
      continue;
    }
    mjpPlugin p;
    mjp_defaultPlugin(&p);
    p.name = LAWS[i].name;
    p.capabilityflags |= mjPLUGIN_ACTUATOR;
    p.nattribute = (int)(sizeof ATTRIBUTES / sizeof ATTRIBUTES[0]);
    p.attributes = ATTRIBUTES;
    p.nstate = nstate;
    p.init = init;
    p.destroy = destroy;
    p.reset = reset;
    p.compute = compute;
    p.advance = advance;
    mjp_registerPlugin(&p);
  }
}
