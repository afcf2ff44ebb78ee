/* mj_step of one robot with plain motors (ctrl = 0) and with the controller plugin, timed side
 * by side: CHUNKS rounds, each STEPS steps of the motors model then STEPS of the plugin model
 * (both from their first keyframe, or qpos0, and reset when a round would pass SECONDS of
 * simulated time), so a slow moment of the machine hits both. Prints, per line, the ns per
 * mj_step of each round: "motors plugin".
 *
 *   mujoco_plugin_cost LIBRARY MOTORS_MJCF PLUGIN_MJCF CHUNKS STEPS */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include <mujoco/mujoco.h>

static double now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e9 + t.tv_nsec;
}

static mjModel *load(const char *path) {
  char error[1000] = "";
  mjModel *m = mj_loadXML(path, NULL, error, sizeof error);
  if (!m) fprintf(stderr, "%s: %s\n", path, error);
  return m;
}

static void start(const mjModel *m, mjData *d) {
  if (m->nkey > 0) mj_resetDataKeyframe(m, d, 0); else mj_resetData(m, d);
}

int main(int argc, char **argv) {
  if (argc != 6) {
    fprintf(stderr, "usage: %s LIBRARY MOTORS_MJCF PLUGIN_MJCF CHUNKS STEPS\n", argv[0]);
    return 2;
  }
  int chunks = atoi(argv[4]), steps = atoi(argv[5]);
  if (chunks < 1 || steps < 1) return 2;
  mj_loadPluginLibrary(argv[1]);
  mjModel *m[2] = {load(argv[2]), load(argv[3])};
  if (!m[0] || !m[1]) return 1;
  mjData *d[2] = {mj_makeData(m[0]), mj_makeData(m[1])};
  for (int k = 0; k < 2; k++) start(m[k], d[k]);
  for (int c = 0; c < chunks; c++) {
    double ns[2];
    for (int k = 0; k < 2; k++) {
      if (d[k]->time > 4.0) start(m[k], d[k]); /* stay within the scenario's first seconds */
      double t0 = now_ns();
      for (int s = 0; s < steps; s++) mj_step(m[k], d[k]);
      ns[k] = (now_ns() - t0) / steps;
    }
    printf("%.1f %.1f\n", ns[0], ns[1]);
  }
  for (int k = 0; k < 2; k++) {
    mj_deleteData(d[k]);
    mj_deleteModel(m[k]);
  }
  return 0;
}
