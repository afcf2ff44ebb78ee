/* A plain MuJoCo application running the generated controller as an engine plugin: no Python,
 * nothing of ours but the plugin library. It loads LIBRARY (python -m ftsm_fast mujoco-plugin),
 * then MJCF (the model with the plugin wired in), resets to its first keyframe if it has one and
 * calls mj_step for SECONDS of simulated time. It prints the number of steps, the wall-clock time
 * per mj_step (ns), the final qpos and the plugin state ([started, sample due, the last sample's
 * index, time origin, fault, u, e(0), controller state, diagnostics]: mujoco_plugin.c), then
 * whether a copy of the data (mj_copyData) steps on exactly as the original for 100 steps.
 *
 *   gcc -std=c99 -O2 -Wall -Wextra -Werror -I$MUJOCO/include run_plugin.c $MUJOCO/libmujoco.so.*
 *       -Wl,-rpath,$MUJOCO -o run_plugin   (MUJOCO: the mujoco Python package's folder)
 *   ./run_plugin build/mujoco/libftsm_fast_arm3.so build/mujoco/arm3_A2.xml 4
 *
 * Exit status 2 for bad arguments, 1 when the model cannot be loaded (the plugin's message on
 * stderr: a bad config value is refused when the data is made). */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include <mujoco/mujoco.h>

static void warn(const char *msg) { fprintf(stderr, "MuJoCo warning: %s\n", msg); }

int main(int argc, char **argv) {
  char *end = NULL, error[1000] = "";
  double seconds = argc == 4 ? strtod(argv[3], &end) : 0.0;
  if (argc != 4 || end == argv[3] || *end || !(seconds > 0 && seconds <= 600)) {
    fprintf(stderr, "usage: %s LIBRARY MJCF SECONDS (0 < SECONDS <= 600)\n", argv[0]);
    return 2;
  }
  mju_user_warning = warn; /* not MuJoCo's default: a log file in the working folder */
  mj_loadPluginLibrary(argv[1]);
  mjModel *m = mj_loadXML(argv[2], NULL, error, sizeof error);
  if (!m) {
    fprintf(stderr, "%s: %s\n", argv[2], error);
    return 1;
  }
  mjData *d = mj_makeData(m);
  if (!d) {
    fprintf(stderr, "%s: the data could not be made\n", argv[2]);
    mj_deleteModel(m);
    return 1;
  }
  if (m->nkey > 0) mj_resetDataKeyframe(m, d, 0);
  long steps = lround(seconds / m->opt.timestep);
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (long k = 0; k < steps; k++) mj_step(m, d);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  double ns = (t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec);
  printf("steps %ld\nns_per_mj_step %.1f\nqpos", steps, steps ? ns / steps : 0.0);
  for (int i = 0; i < m->nq; i++) printf(" %.17g", d->qpos[i]);
  printf("\nplugin_state");
  for (int i = 0; i < m->npluginstate; i++) printf(" %.17g", d->plugin_state[i]);
  /* a copy of the data steps on exactly as the original (the controller's state is MuJoCo's) */
  mjData *twin = mj_copyData(NULL, m, d);
  int same = twin != NULL;
  for (int k = 0; same && k < 100; k++) {
    mj_step(m, d);
    mj_step(m, twin);
  }
  for (int i = 0; same && i < m->nq; i++) same = d->qpos[i] == twin->qpos[i];
  printf("\ncopy_steps_alike %d\n", same);
  mj_deleteData(twin);
  mj_deleteData(d);
  mj_deleteModel(m);
  return 0;
}
