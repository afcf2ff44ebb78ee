"""RealAIGym on our engine beside DFKI's own code, in one run: the equivalence sample and the
speed.

* **Equivalence**: a sample of cases covering every criterion, run on our engine and in DFKI's
  simulator (:func:`ftsm_fast.testing.dfki.dfki_case`, the case's seed driving both): our
  generated law (``step_free`` tracking DFKI's iLQR swing-up, through the adapter in DFKI's
  simulator) and DFKI's TVLQR entry (called from our compiled plant). Per case: both success
  flags, the largest state difference over the run and at the end, and the final state's
  margin to the success check's nearest threshold.
* **Speed**: the full protocol (722 simulations + the nominal one) for the generated law,
  in-process and on a local Dask cluster of every core; DFKI's ``benchmarker`` timed on the
  same law (through the adapter) on the first cases of the delay sweep, interleaved with our
  engine on the same cases.

``python -m benchmarks.realaigym [--cases N] [--out DIR]`` writes ``DIR/benchmark.json`` and
``DIR/benchmark.md`` (default ``docs/realaigym``). Needs DFKI's package and the shared DFKI
folder (its TVLQR entries and trajectories).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ftsm_fast.cli import bounded_int, output_folder  # noqa: E402
from ftsm_fast.cli import run as run_cli  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DFKI = REPO.parent / "shared" / "dfki"
ENTRIES = {"pendubot": "con_ilqr_tvlqr_lqr.py", "acrobot": "con_ilqr_tvlqr.py"}
#: Repetitions per random criterion in the sample, and indices per swept criterion.
SAMPLE_INDICES = (0, 5, 10, 15, 20)


def trajectory(robot: str) -> Path:
    return DFKI / "data" / "trajectories" / "design_C.1" / "model_1.1" / robot / "ilqr_1" / \
        "trajectory.csv"


def entry(robot: str) -> Path:
    return DFKI / "leaderboard" / robot / "robustness_v2" / ENTRIES[robot]


def sample(robot: str, size: int):
    """``size`` cases spread over every criterion (the nominal one first)."""
    from ftsm_fast.realaigym import protocol as P

    cases = P.cases(P.leaderboard_plant(robot), (P.NOMINAL, *P.CRITERIA))
    picked = [cases[0]]
    by = {c: [k for k in cases if k.criterion == c] for c in P.CRITERIA}
    while len(picked) < size:
        for c in P.CRITERIA:
            pool = [k for k in by[c] if k not in picked]
            if pool and len(picked) < size:
                picked.append(pool[(len(picked) * 37) % len(pool)])
    return picked


def margin(x) -> float:
    """How far the final state is inside (> 0) or outside (< 0) the success check's box:
    the smallest ε_i − |wrapped x_i − goal_i|."""
    import numpy as np

    from ftsm_fast.realaigym import protocol as P

    return float(np.min(np.array(P.EPSILON) - np.abs(P.wrap_top(x) - np.array(P.GOAL))))


def equivalence(robot: str, kind: str, size: int, progress=print) -> dict:
    """The sample of ``kind`` ("generated": our law, "python": DFKI's TVLQR) on both engines."""
    import numpy as np

    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.benchmark import Settings, run_cases
    from ftsm_fast.realaigym.controllers import load_entry
    from ftsm_fast.realaigym.dfki_adapter import GeneratedController
    from ftsm_fast.testing.dfki import dfki_case

    if kind == "generated":
        settings = Settings(robot, "step_free", "generated", {}, str(trajectory(robot)), None,
                            P.CRITERIA, 0)
        theirs_controller = GeneratedController(robot, "step_free", trajectory(robot))
    else:
        settings = Settings(robot, str(entry(robot)), "python", {}, None, None, P.CRITERIA, 0)
        theirs_controller = load_entry(entry(robot))
    rows = []
    for i, case in enumerate(sample(robot, size)):
        ours = run_cases(asdict(settings), [asdict(case)], keep_states=True)[0]
        theirs = dfki_case(case, settings.plant(), theirs_controller)
        same_shape = theirs.shape == ours["states"].shape
        diff = np.abs(theirs - ours["states"]) if same_shape else None
        rows.append({"case_id": case.case_id, "criterion": case.criterion,
                     "success_ours": ours["success"],
                     "success_dfki": P.success(theirs[-1]),
                     "max_state_difference": float(diff.max()) if same_shape else None,
                     "final_state_difference": float(diff[-1].max()) if same_shape else None,
                     "final_margin": margin(theirs[-1])})
        progress(f"  {robot} {kind} {i + 1}/{size} {case.case_id}:"
                 f" {rows[-1]['final_state_difference']:.2e}")
    return {"robot": robot, "controller": settings.controller if kind == "generated"
            else ENTRIES[robot], "cases": rows,
            "same_flags": sum(r["success_ours"] == r["success_dfki"] for r in rows),
            "successes": sum(r["success_dfki"] for r in rows),
            "within_1e-6": sum(r["final_state_difference"] is not None
                               and r["final_state_difference"] <= 1e-6 for r in rows)}


def speed(robot: str, dfki_cases: int, progress=print) -> dict:
    """The full protocol's wall time for the generated law, and DFKI's benchmarker on the
    first ``dfki_cases`` delay cases beside our engine on the same ones (interleaved)."""
    from double_pendulum.analysis.benchmark import benchmarker
    from double_pendulum.model.model_parameters import model_parameters

    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.benchmark import Settings, run_benchmark, run_cases
    from ftsm_fast.realaigym.dfki_adapter import GeneratedController

    settings = Settings(robot, "step_free", "generated", {}, str(trajectory(robot)), None,
                        (P.NOMINAL, *P.CRITERIA), 0)
    walls = {}
    for workers in (0, None):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            run_benchmark(settings, out, workers=workers, progress=False)
            walls["in_process" if workers == 0 else "dask_all_cores"] = \
                time.perf_counter() - t0
        progress(f"  {robot} full protocol: {walls}")
    mpar = model_parameters(filepath=str(P.NOMINAL_FILE))
    plant = P.leaderboard_plant(robot)
    mpar.set_torque_limit(list(plant.tl))
    mpar.set_motor_inertia(0.0)
    mpar.set_damping([0.0, 0.0])
    mpar.set_cfric([0.0, 0.0])
    adapter = GeneratedController(robot, "step_free", trajectory(robot))
    ben = benchmarker(controller=adapter, x0=list(P.X0), dt=P.DT, t_final=P.T_FINAL,
                      goal=list(P.GOAL), epsilon=list(P.EPSILON), check_only_final_state=True,
                      integrator="runge_kutta")
    ben.set_model_parameter(model_pars=mpar)
    delay_cases = [c for c in P.cases(plant, ("delay",))][:dfki_cases]
    theirs, ours = [], []
    for case in delay_cases:  # interleaved: one DFKI case, then ours on the same case
        t0 = time.perf_counter()
        ben.check_delay_robustness(delay_mode="posvel", delays=[case.value])
        theirs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_cases(asdict(settings), [asdict(case)])
        ours.append(time.perf_counter() - t0)
    per_dfki = statistics.median(theirs)
    total = 722 + 1
    return {"robot": robot, "protocol_wall_s": walls, "simulations": total,
            "dfki_per_case_s": {"median": per_dfki, "min": min(theirs), "max": max(theirs),
                                "cases": len(theirs)},
            "ours_per_case_s": {"median": statistics.median(ours), "min": min(ours),
                                "max": max(ours)},
            "per_case_ratio": per_dfki / statistics.median(ours),
            "dfki_protocol_estimate_s": per_dfki * total,
            "protocol_ratio": per_dfki * total / walls["dask_all_cores"]}


def gym_speed(robot: str = "pendubot", steps: int = 2000, rounds: int = 3,
              copies: int = 256) -> dict:
    """Environment steps per second: ours (single, and vectorized over ``copies``) beside
    DFKI's ``CustomEnv`` on its Python plant (same dt, no reward), interleaved in rounds."""
    import gymnasium as gym
    import numpy as np
    from double_pendulum.simulation.gym_env import CustomEnv, double_pendulum_dynamics_func
    from double_pendulum.simulation.simulation import Simulator

    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.gym_env import DoublePendulumEnv, DoublePendulumVectorEnv
    from ftsm_fast.testing.dfki import dfki_plant

    p = P.leaderboard_plant(robot)
    plant = dfki_plant(p)
    dyn = double_pendulum_dynamics_func(simulator=Simulator(plant=plant), dt=P.DT,
                                        integrator="runge_kutta", robot=robot,
                                        state_representation=2, torque_limit=list(p.tl))
    theirs = CustomEnv(dyn, lambda obs, act: 0.0, lambda obs: False,
                       lambda: np.array([-1.0, -1.0, 0.0, 0.0]),
                       act_space=gym.spaces.Box(np.array([-1.0]), np.array([1.0])),
                       max_episode_steps=10**9)
    single = DoublePendulumEnv(robot, max_steps=steps + 1, reward=None)
    vector = DoublePendulumVectorEnv(copies, robot, max_steps=steps + 1, reward=None)
    action, actions = np.array([0.1], np.float32), np.full((copies, 1), 0.1)
    rates = {"dfki": [], "ours": [], "ours_vector": []}
    for _ in range(rounds + 1):  # the first round warms up (compiles) and is dropped
        for name, env, act, per in (("dfki", theirs, action, 1), ("ours", single, action, 1),
                                    ("ours_vector", vector, actions, copies)):
            env.reset(seed=0)
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(act)
            rates[name].append(steps * per / (time.perf_counter() - t0))
    rates = {k: v[1:] for k, v in rates.items()}
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {"robot": robot, "steps_per_s": rates, "median_steps_per_s": med,
            "ratio_single": med["ours"] / med["dfki"],
            "ratio_vector": med["ours_vector"] / med["dfki"], "copies": copies}


def markdown(res: dict) -> str:
    lines = ["# RealAIGym on our engine beside DFKI's code", "",
             "Produced by `python -m benchmarks.realaigym` (one run, 2 cores).", "",
             "## Speed (generated law `step_free`, full protocol of 723 simulations)", "",
             "| robot | ours, all cores (s) | ours, one process (s) | DFKI per case (s, median"
             " [min, max] of n) | ours per case (ms) | DFKI's protocol, estimated (s) | ratio |",
             "|---|---|---|---|---|---|---|"]
    for s in res["speed"]:
        d, o = s["dfki_per_case_s"], s["ours_per_case_s"]
        lines.append(f"| {s['robot']} | {s['protocol_wall_s']['dask_all_cores']:.1f} |"
                     f" {s['protocol_wall_s']['in_process']:.1f} | {d['median']:.2f}"
                     f" [{d['min']:.2f}, {d['max']:.2f}] of {d['cases']} |"
                     f" {1e3 * o['median']:.1f} | {s['dfki_protocol_estimate_s']:.0f} |"
                     f" {s['protocol_ratio']:.0f}× |")
    g = res["gym"]
    m = g["median_steps_per_s"]
    lines += ["", "## Gymnasium environment (steps per second, median of "
              f"{len(g['steps_per_s']['dfki'])} interleaved rounds, {g['robot']})", "",
              "| DFKI's CustomEnv | ours | ours, vectorized |", "|---|---|---|",
              f"| {m['dfki']:.0f} | {m['ours']:.0f} ({g['ratio_single']:.0f}×) |"
              f" {m['ours_vector']:.0f} over {g['copies']} copies ({g['ratio_vector']:.0f}×) |"]
    lines += ["", "## Equivalence sample", "",
              "| robot | controller | cases | same success flag | DFKI successes |"
              " final state within 1e-6 | largest final difference |",
              "|---|---|---|---|---|---|---|"]
    for e in res["equivalence"]:
        worst = max(r["final_state_difference"] for r in e["cases"])
        lines.append(f"| {e['robot']} | {e['controller']} | {len(e['cases'])} |"
                     f" {e['same_flags']} | {e['successes']} | {e['within_1e-6']} |"
                     f" {worst:.1e} |")
    far = [(e["robot"], e["controller"], r) for e in res["equivalence"] for r in e["cases"]
           if r["final_state_difference"] > 1e-6]
    if far:
        lines += ["", "Cases whose final states differ by more than 1e-6:", ""]
        lines += [f"- {rb} {ct} `{r['case_id']}`: {r['final_state_difference']:.1e} (largest"
                  f" over the run {r['max_state_difference']:.1e}; final margin to the check"
                  f" {r['final_margin']:.3f})" for rb, ct, r in far]
    return "\n".join(lines) + "\n"


def tvlqr_table(folder: Path) -> str:
    """DFKI's TVLQR entries scored by our command (``folder/tvlqr_<robot>/score.json``) beside
    their published fractions: the table of docs/realaigym.md."""
    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.scores import published

    entry_name = {"pendubot": "ilqr_tvlqr_lqr", "acrobot": "ilqr_tvlqr"}
    lines = ["| robot | | " + " | ".join(P.CRITERIA) + " | overall |",
             "|---|---|" + "---|" * (len(P.CRITERIA) + 1)]
    for robot in ("pendubot", "acrobot"):
        score = json.loads((folder / f"tvlqr_{robot}" / "score.json").read_text())
        pub = next(e for e in published(robot).values() if e["entry"] == entry_name[robot])
        per = score["criteria"]
        ours = []
        for c in P.CRITERIA:
            cell = f"{per[c]['score']:.3f}"
            if "interval95" in per[c]:
                lo, hi = per[c]["interval95"]
                cell += f" [{lo:.3f}, {hi:.3f}]"
            ours.append(cell)
        lines.append(f"| {robot} | published | " + " | ".join(f"{pub[c]:.3f}" for c in P.CRITERIA)
                     + f" | {pub['overall']:.3f} |")
        lines.append(f"| {robot} | ours | " + " | ".join(ours) + f" | {score['overall']:.3f} |")
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.realaigym", description=__doc__)
    parser.add_argument("--cases", type=bounded_int(1, 722), default=30,
                        help="cases per sample (each robot, each controller)")
    parser.add_argument("--dfki-cases", type=bounded_int(1, 21), default=10,
                        help="delay cases DFKI's benchmarker is timed on")
    parser.add_argument("--out", type=output_folder, default=REPO / "docs" / "realaigym")
    parser.add_argument("--tvlqr-table", action="store_true",
                        help="only write OUT/tvlqr.md from OUT/tvlqr_*/score.json")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    if args.tvlqr_table:
        (out / "tvlqr.md").write_text(tvlqr_table(out))
        return 0
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    res = {"speed": [speed(r, args.dfki_cases, say) for r in ("pendubot", "acrobot")],
           "gym": gym_speed(),
           "equivalence": [equivalence(r, k, args.cases, say) for r in ("pendubot", "acrobot")
                           for k in ("generated", "python")]}
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "benchmark.md").write_text(markdown(res))
    print(markdown(res))
    return 0


if __name__ == "__main__":
    run_cli(main)
