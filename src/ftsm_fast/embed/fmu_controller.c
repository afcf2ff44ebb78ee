/* FMI 2.0 Co-Simulation wrapper around a generated controller step (observer + law 44).
 *
 * Model-independent: everything model-specific (sizes, value references, start values, parameter
 * ranges, the step function's name) comes from fmu_config.h, written by `python -m ftsm_fast fmu`.
 *
 * All variables are Reals in one array indexed by value reference (layout in
 * modelDescription.xml). fmi2DoStep(t, h) samples the inputs at t, runs one controller sample with
 * dt = h and sets the outputs to the command for [t, t + h): a zero-order hold, as on a robot.
 * e(0) = q(0) - q_d(0) and z(0) = qd(0) + delta0 are taken at the first step whose inputs are all
 * finite; before it the command is u = 0 with fault 1. That step starts the run: the step's t is
 * the time since then (the communication point minus the run's start, whatever the experiment's
 * startTime), so s(0) = 0 whenever the experiment starts; a communication point before the
 * run's start is the step's fault 5 (u = 0). The step is the lumped twin: the model
 * parameters are lumped once, when initialisation ends (fmi2ExitInitializationMode, after their
 * range check; again after fmi2Reset), the only time FMI 2.0 lets a fixed parameter change.
 *
 * Robustness: a handle is a token (pool slot and the instantiation's generation), never a
 * pointer: one that this library did not hand out, or has freed, is refused with fmi2Error, also
 * after its slot went to a new instance (the generation differs), and checking one dereferences
 * nothing; fmi2Instantiate and fmi2FreeInstance claim and release slots atomically, so
 * concurrent instantiations never share one; calls are checked against the FMI 2.0 state machine; outputs can never be set, fixed
 * parameters only before initialisation ends, where they are range-checked (a failure is
 * fmi2Error with a logged message naming the variable). A controller fault is not an FMI error:
 * it is reported in the output `fault` with the safe command u = 0. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

enum { CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_PARAMETER };
enum { CHECK_FINITE, CHECK_RANGE, CHECK_INTEGER };

#include "fmu_config.h" /* uses the enums above */
#include MODEL_HEADER

#define MAX_INSTANCES 64
#define MAX(a, b) ((a) > (b) ? (a) : (b))
enum { MODE_FREE, MODE_INSTANTIATED, MODE_INIT, MODE_STEP, MODE_TERMINATED, MODE_ERROR };

typedef struct {
  int mode;
  int claimed;         /* 0 free, 1 held: changed only by compare-and-swap */
  uintptr_t generation; /* of the instantiation holding the slot (its handle carries it) */
  int started;
  double t_start;      /* the communication point of the run's first sample */
  double r[NV];
  double state[STATE_LEN], state_next[STATE_LEN], e0[N], t, lumped[LUMPED_LEN];
  const double *arg[MAX(STEP_SZ_ARG, LUMP_SZ_ARG)];
  double *res[MAX(STEP_SZ_RES, LUMP_SZ_RES)];
  casadi_int iw[MAX(STEP_SZ_IW, LUMP_SZ_IW) + 1];
  double w[MAX(STEP_SZ_W, LUMP_SZ_W) + 1];
  char name[64];
  fmi2CallbackFunctions cb;
} Instance;

static Instance POOL[MAX_INSTANCES];
static uintptr_t GENERATIONS; /* instantiations so far (atomic increments) */

#define SLOT_BITS 8 /* a handle is (generation << SLOT_BITS) | (slot + 1): never NULL */

/* The instance of handle c, or NULL: integer arithmetic only, so any value is safe to test. */
static Instance *instance(fmi2Component c) {
  uintptr_t token = (uintptr_t)c, slot = (token & ((1u << SLOT_BITS) - 1)) - 1;
  if (c == NULL || slot >= MAX_INSTANCES) return NULL;
  Instance *s = &POOL[slot];
  return s->mode == MODE_FREE || s->generation != token >> SLOT_BITS ? NULL : s;
}

/* The message is the logger's format argument (most importers print it as is), so it must hold
 * no conversion: every '%' is replaced. */
static void log_error(Instance *s, const char *msg) {
  char text[256];
  size_t i = 0;
  for (; msg[i] && i + 1 < sizeof text; i++) text[i] = msg[i] == '%' ? '#' : msg[i];
  text[i] = '\0';
  if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, fmi2Error, "logError", text);
}

static fmi2Status fail(Instance *s, const char *msg) {
  log_error(s, msg);
  return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
  (void)on; (void)n; (void)cat;
  return instance(c) ? fmi2OK : fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String loc,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
  (void)loc; (void)vis; (void)log;
  casadi_int n_arg, n_res, n_iw, n_w;
  if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
  if (STEP_WORK(&n_arg, &n_res, &n_iw, &n_w) || n_arg > STEP_SZ_ARG || n_res > STEP_SZ_RES ||
      n_iw > STEP_SZ_IW || n_w > STEP_SZ_W)
    return NULL;
  if (LUMP_WORK(&n_arg, &n_res, &n_iw, &n_w) || n_arg > LUMP_SZ_ARG || n_res > LUMP_SZ_RES ||
      n_iw > LUMP_SZ_IW || n_w > LUMP_SZ_W)
    return NULL;
  for (uintptr_t i = 0; i < MAX_INSTANCES; i++) {
    Instance *s = &POOL[i];
    if (!__sync_bool_compare_and_swap(&s->claimed, 0, 1)) continue; /* another caller's */
    uintptr_t generation = __sync_add_and_fetch(&GENERATIONS, 1) &
                           (UINTPTR_MAX >> SLOT_BITS);
    memset((char *)s + offsetof(Instance, started), 0, sizeof *s - offsetof(Instance, started));
    memcpy(s->r, START, sizeof START);
    if (cb) s->cb = *cb;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "");
    s->generation = generation;
    __sync_synchronize(); /* the instance is whole before its handle can be valid */
    s->mode = MODE_INSTANTIATED;
    return (fmi2Component)((generation << SLOT_BITS) | (i + 1));
  }
  return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
  Instance *s = instance(c);
  if (!s) return;
  s->mode = MODE_FREE;
  s->generation = 0;
  __sync_synchronize();
  __sync_bool_compare_and_swap(&s->claimed, 1, 0);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_on, fmi2Real t1) {
  (void)tol_on; (void)tol; (void)stop_on; (void)t1;
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode != MODE_INSTANTIATED) return fail(s, "fmi2SetupExperiment: not instantiated");
  if (!isfinite(t0)) return fail(s, "fmi2SetupExperiment: startTime must be finite");
  s->t = t0;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode != MODE_INSTANTIATED) return fail(s, "fmi2EnterInitializationMode: wrong state");
  s->mode = MODE_INIT;
  return fmi2OK;
}

/* Every parameter in its range (gains: the law's conditions; model parameters: > 0 or >= 0). */
static fmi2Status check_parameters(Instance *s) {
  char msg[160];
  for (int i = 0; i < NV; i++) {
    if (CAUSALITY[i] != CAUSALITY_PARAMETER) continue;
    double x = s->r[i], lo = LOW[i], hi = HIGH_REF[i] >= 0 ? s->r[HIGH_REF[i]] : HIGH[i];
    int bad = !isfinite(x);
    if (!bad && CHECK[i] != CHECK_FINITE)
      bad = (LOW_OPEN[i] ? !(x > lo) : !(x >= lo)) || (HIGH_OPEN[i] ? !(x < hi) : !(x <= hi));
    if (!bad && CHECK[i] == CHECK_INTEGER) bad = x != floor(x);
    if (bad) {
      snprintf(msg, sizeof msg, "parameter %s = %g is out of range %s%g, %g%s%s", NAME[i], x,
               LOW_OPEN[i] ? "(" : "[", lo, hi, HIGH_OPEN[i] ? ")" : "]",
               CHECK[i] == CHECK_INTEGER ? " (an integer)" : "");
      s->mode = MODE_ERROR;
      return fail(s, msg);
    }
  }
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode != MODE_INIT) return fail(s, "fmi2ExitInitializationMode: not initialising");
  if (check_parameters(s) != fmi2OK) return fmi2Error;
  s->arg[0] = s->r + VR_PARAMS; /* the lumped vector of the parameters just checked */
  s->res[0] = s->lumped;
  if (LUMP(s->arg, s->res, s->iw, s->w, 0)) {
    s->mode = MODE_ERROR;
    return fail(s, "fmi2ExitInitializationMode: the generated lumping failed");
  }
  s->mode = MODE_STEP;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode != MODE_STEP) return fail(s, "fmi2Terminate: not simulating");
  s->mode = MODE_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  memcpy(s->r, START, sizeof START);
  s->started = 0;
  s->mode = MODE_INSTANTIATED;
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (n && (!vr || !v)) return fail(s, "fmi2GetReal: NULL array");
  for (size_t i = 0; i < n; i++) {
    if (vr[i] >= NV) return fail(s, "fmi2GetReal: unknown value reference");
    v[i] = s->r[vr[i]];
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
  char msg[128];
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode == MODE_ERROR || s->mode == MODE_TERMINATED)
    return fail(s, "fmi2SetReal: instance terminated or in error");
  if (n && (!vr || !v)) return fail(s, "fmi2SetReal: NULL array");
  for (size_t i = 0; i < n; i++) {
    if (vr[i] >= NV) return fail(s, "fmi2SetReal: unknown value reference");
    if (CAUSALITY[vr[i]] == CAUSALITY_OUTPUT) {
      snprintf(msg, sizeof msg, "fmi2SetReal: %s is an output and cannot be set", NAME[vr[i]]);
      return fail(s, msg);
    }
    if (CAUSALITY[vr[i]] == CAUSALITY_PARAMETER && s->mode == MODE_STEP) {
      snprintf(msg, sizeof msg, "fmi2SetReal: %s is a fixed parameter; set it before"
               " fmi2ExitInitializationMode", NAME[vr[i]]);
      return fail(s, msg);
    }
  }
  for (size_t i = 0; i < n; i++) s->r[vr[i]] = v[i];
  return fmi2OK;
}

static int inputs_finite(const Instance *s) {
  for (int i = 0; i < NV; i++)
    if (CAUSALITY[i] == CAUSALITY_INPUT && !isfinite(s->r[i])) return 0;
  return 1;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
  (void)no_prior;
  Instance *s = instance(c);
  if (!s) return fmi2Error;
  if (s->mode != MODE_STEP) return fail(s, "fmi2DoStep: not initialised (or terminated)");
  if (!isfinite(t) || !(h > 0.0) || !isfinite(h))
    return fail(s, "fmi2DoStep: currentCommunicationPoint must be finite and the step size > 0");
  double dt = h, fault = 0.0;
  if (!s->started) {
    if (!inputs_finite(s)) { /* e(0) and z(0) would be NaN forever: wait for a finite sample */
      for (int i = 0; i < N; i++) s->r[VR_U + i] = 0.0;
      for (int i = 0; i < DIAG_LEN; i++) s->r[VR_DIAG + i] = 0.0;
      s->r[VR_FAULT] = FAULT_NONFINITE_INPUT;
      s->t = t + h;
      return fmi2OK;
    }
    for (int i = 0; i < N; i++) {
      s->e0[i] = s->r[VR_Q + ACTIVE[i]] - s->r[VR_QREF + i];
      s->state[i] = s->r[VR_QD + ACTIVE[i]] + s->r[VR_DELTA0 + i];
      s->state[N + i] = 0.0;
    }
    s->started = 1;
    s->t_start = t;
  }
  double t_run = t - s->t_start; /* < 0 (before the run's start) is the step's fault 5 */
  s->arg[0] = &t_run; s->arg[1] = s->r + VR_Q; s->arg[2] = s->r + VR_QD; s->arg[3] = s->state;
  s->arg[4] = s->r + VR_QREF; s->arg[5] = s->r + VR_QDREF; s->arg[6] = s->r + VR_QDDREF;
  s->arg[7] = s->e0; s->arg[8] = s->r + VR_GAINS; s->arg[9] = s->lumped;
  s->arg[10] = &dt;
  s->res[0] = s->r + VR_U; s->res[1] = s->state_next; s->res[2] = s->r + VR_DIAG; s->res[3] = &fault;
  if (STEP(s->arg, s->res, s->iw, s->w, 0)) {
    s->mode = MODE_ERROR;
    return fail(s, "fmi2DoStep: the generated step failed");
  }
  s->r[VR_FAULT] = fault;
  memcpy(s->state, s->state_next, sizeof s->state);
  s->t = t + h;
  return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

/* Not provided by this FMU (no Integer/Boolean/String variables, no state save/restore). */
#define UNSUPPORTED_ARRAY(fn, T)                                                         \
  fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) {      \
    (void)vr; (void)v;                                                                   \
    return instance(c) && n == 0 ? fmi2OK : fmi2Error;                                   \
  }
UNSUPPORTED_ARRAY(fmi2GetInteger, fmi2Integer)
UNSUPPORTED_ARRAY(fmi2GetBoolean, fmi2Boolean)
UNSUPPORTED_ARRAY(fmi2GetString, fmi2String)
UNSUPPORTED_ARRAY(fmi2SetInteger, const fmi2Integer)
UNSUPPORTED_ARRAY(fmi2SetBoolean, const fmi2Boolean)
UNSUPPORTED_ARRAY(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)c; (void)st; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
  (void)c; (void)st; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
  (void)c; (void)st; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *st) { (void)c; (void)b; (void)n; (void)st; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
  (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
  (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
  (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
  (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
  Instance *s = instance(c);
  if (!s || !v || k != fmi2LastSuccessfulTime) return fmi2Discard;
  *v = s->t;
  return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
  (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
  (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
  (void)c; (void)k; (void)v; return fmi2Discard; }
