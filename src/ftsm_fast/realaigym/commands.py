"""``python -m ftsm_fast realaigym``: a controller through RealAIGym's robustness protocol (v2)."""

from __future__ import annotations

from ftsm_fast.cli import bounded_float, bounded_int, nonempty, nonempty_path, output_folder


def _criteria(text: str) -> tuple[str, ...]:
    from ftsm_fast.realaigym.protocol import CRITERIA, NOMINAL

    names = tuple(x.strip() for x in text.split(",") if x.strip())
    for n in names:
        if n not in (*CRITERIA, NOMINAL):
            import argparse

            raise argparse.ArgumentTypeError(f"unknown criterion {n!r} (known:"
                                             f" {', '.join((*CRITERIA, NOMINAL))})")
    return names


def settings_of(args):
    """The :class:`~ftsm_fast.realaigym.benchmark.Settings` of the command line."""
    from ftsm_fast.core.validation import SpecError
    from ftsm_fast.realaigym.benchmark import Settings
    from ftsm_fast.realaigym.controllers import default_controller, model_of
    from ftsm_fast.realaigym.protocol import CRITERIA, NOMINAL

    if args.entry is not None:
        if args.controller or args.trajectory or args.params:
            raise SpecError("--entry sets the controller, trajectory and parameters; leave"
                            " out --controller, --trajectory and --params")
        from ftsm_fast.realaigym.swingup import read_entry

        e = read_entry(args.entry, args.robot)
        model_of(args.robot).trackers[e.tracker]  # an unknown name: the registry's error
        gains = dict(e.gains)
        if args.gains is not None:  # a [gains.<tracker>] table overrides the entry's gains
            from ftsm_fast.core.gains import gains_for

            gains.update(gains_for(args.gains, e.tracker)[1])
        return Settings(args.robot, e.tracker, "tracker", gains, e.trajectory, e.params,
                        args.criteria or (NOMINAL, *CRITERIA), args.seed)
    controller = args.controller or default_controller(args.robot)
    gains: dict = {}
    if controller.endswith(".py"):
        if args.gains is not None or args.trajectory is not None:
            raise SpecError("--gains and --trajectory are for our generated controllers; a"
                            f" DFKI entry ({controller}) sets its own")
        kind = "python"
    else:
        kind = "generated"
        model = model_of(args.robot)
        model.controllers[controller]  # an unknown name: the registry's error
        if args.gains is not None:
            from ftsm_fast.core.gains import gains_for

            controller, gains = gains_for(args.gains, controller)
        if args.trajectory is None:
            raise SpecError(f"--trajectory: {controller} tracks a reference; give a swing-up"
                            " trajectory (DFKI's CSV: time, pos1, pos2, vel1, vel2, …)")
    # paths as given (relative to where the command runs: the workers of a local cluster
    # start there too), so settings.json names no folder of this machine
    return Settings(args.robot, controller, kind, gains,
                    None if args.trajectory is None else str(args.trajectory),
                    None if args.params is None else str(args.params),
                    args.criteria or (NOMINAL, *CRITERIA), args.seed)


def _realaigym(args) -> int:
    from ftsm_fast.realaigym.benchmark import run_benchmark

    score = run_benchmark(settings_of(args), args.out, workers=args.workers,
                          scheduler=args.scheduler)
    for c, e in score["criteria"].items():
        extra = f"  95 % [{e['interval95'][0]:.3f}, {e['interval95'][1]:.3f}]" \
            if "interval95" in e else ""
        print(f"{c:18s} {e['score']:.3f} ({e['successes']}/{e['points']}){extra}")
    if "overall" in score:
        print(f"{'overall':18s} {score['overall']:.3f}")
    if "nominal" in score:
        n = score["nominal"]
        swing = "—" if n["swingup_time"] is None else f"{n['swingup_time']:.3f} s"
        print(f"nominal: success {n['success']}, swing-up time {swing}, final state"
              f" {[round(x, 4) for x in n['final_state']]}")
    print(f"results: {args.out}/scores.yml, score.json, cases.parquet, scores.png, report.md")
    return 0


def _check(args, sub) -> None:
    if args.workers is not None and args.scheduler:
        sub.error("argument --workers: the workers of --scheduler are started by hand")


def _interrupted(args) -> str:
    return (f"; the finished batches are in {args.out}/cases: rerun the same command to"
            " resume")


def add_commands(sub) -> None:
    """The ``realaigym`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("realaigym", help="score a controller on RealAIGym's robustness"
                       " leaderboard protocol (v2)")
    p.add_argument("robot", choices=("pendubot", "acrobot"),
                   help="the double pendulum with its elbow (pendubot) or shoulder (acrobot)"
                   " passive")
    p.add_argument("--controller", type=nonempty, default=None,
                   help="a registry controller (python -m ftsm_fast list; default: the one for"
                   " a free passive joint) or a DFKI entry file con_*.py defining"
                   " 'controller' (needs DFKI's double_pendulum package)")
    p.add_argument("--entry", type=nonempty, default=None, metavar="DIR|ftsm",
                   help="a swing-up entry folder (entry.toml + trajectory.csv, written by"
                   " `swingup`), or 'ftsm': the tuned entry shipped for the robot")
    p.add_argument("--params", type=nonempty_path, default=None, metavar="FILE.yml",
                   help="DFKI model_parameters.yml of the nominal plant (default: the"
                   " leaderboard's, design C.1 model 1.0 with Ir = b = cf = 0); the"
                   " leaderboard's torque limits apply")
    p.add_argument("--gains", type=nonempty_path, default=None, metavar="FILE",
                   help="a gains file ([gains.<controller>] tables) for a registry controller;"
                   " with --entry, its [gains.<tracker>] table overrides the entry's gains")
    p.add_argument("--trajectory", type=nonempty_path, default=None, metavar="FILE.csv",
                   help="the reference a registry controller tracks (DFKI's trajectory CSV)")
    p.add_argument("--criteria", type=_criteria, default=None,
                   help="comma-separated subset of model, measurement_noise, u_noise,"
                   " u_responsiveness, delay, perturbation, nominal (default: all)")
    p.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=0,
                   help="base seed of the random criteria (each case's seed is recorded)")
    p.add_argument("--workers", type=bounded_int(0, 1024), default=None,
                   help="worker processes of the local Dask cluster (default: one per core;"
                   " 0: run in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--out", required=True, type=output_folder,
                   help="folder of the results; rerunning into it resumes")
    p.set_defaults(func=_realaigym, check=_check, interrupted=_interrupted)


def _swingup(args) -> int:
    import shutil

    from ftsm_fast.describe.double_pendulum import read_parameters
    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym import swingup as S
    from ftsm_fast.realaigym import trajectory_file as T
    from ftsm_fast.realaigym.controllers import model_of

    model = model_of(args.robot)
    nominal = None if args.params is None else read_parameters(args.params)
    plant = P.leaderboard_plant(args.robot) if nominal is None else \
        nominal.replace(tl=P.leaderboard_plant(args.robot).tl)
    shipped = S.read_entry("ftsm", args.robot)
    # the TVLQR weights the shipped gains were tuned with, unless given
    weights = shipped.design if not args.tune else {}
    Q = args.q if args.q is not None else weights.get("Q", S.Design.Q)
    R = args.r if args.r is not None else weights.get("R", S.Design.R)
    design = S.Design(duration=args.duration, torque_fraction=args.torque_fraction,
                      Q=tuple(float(x) for x in Q), R=float(R))
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.trajectory is None:
        print(f"swingup {args.robot}: multiple shooting, {design.duration} s, |u| <="
              f" {design.torque_fraction} x the limit (IPOPT) …", flush=True)
        times, states, torques, stats = S.optimize(model, plant, design)
        print(f"  {stats['return_status']} after {stats['iterations']} iterations, cost"
              f" {stats['cost']:.4g}, max |u| {abs(torques).max():.3f} N m")
        source = "our multiple shooting (IPOPT)"
    else:
        times, states, torques, _ = T.read_schedule(args.trajectory, args.robot)
        source = f"the trajectory of {args.trajectory.name}"
    params = None
    if args.params is not None:
        shutil.copyfile(args.params, out / "model_parameters.yml")
        params = "model_parameters.yml"
    K = S.tvlqr(model, plant, states, torques, design)
    T.write_trajectory(out / "trajectory.csv", args.robot, times, states, torques, K)
    if args.tune:
        from dataclasses import replace

        from ftsm_fast.realaigym.swingup_tuning import tune

        print(f"tuning {args.tune} trials on the full protocol (tuning seed) …", flush=True)
        best = tune(args.robot, out, model, plant, design, states, torques, times,
                    None if params is None else str(out / params), args.tune)
        design = replace(design, Q=tuple(best["design"]["Q"]), R=best["design"]["R"])
        gains, how = best["gains"], f"tuned ({args.tune} trials, overall {best['score']:.3f})"
        K = S.tvlqr(model, plant, states, torques, design)
        T.write_trajectory(out / "trajectory.csv", args.robot, times, states, torques, K)
    else:
        from ftsm_fast.realaigym.swingup_tuning import select_variant

        gains, checked = select_variant(args.robot, out, shipped.gains,
                                        None if params is None else str(out / params))
        print("checked on this plant (nominal case; model criterion):")
        for variant, ok, model_score in checked:
            print(f"  {variant or 'the shipped gains'}: nominal {'swings up' if ok else 'fails'},"
                  f" model {model_score:.3f}")
        how = ("the shipped entry's gains and TVLQR weights, "
               + (", ".join(f"{k} = {v:g}" for k, v in gains.items()
                            if shipped.gains.get(k) != v) or "unchanged")
               + " after the check on this plant")
    S.write_entry(out, args.robot, gains, design, params,
                  f"{args.robot} swing-up: {source}, TVLQR surface rows from our"
                  f" linearisation; {how}")
    print(f"wrote {out}/trajectory.csv and {out}/entry.toml; score it with"
          f" `python -m ftsm_fast realaigym {args.robot} --entry {out} --out RESULTS`")
    return 0


def add_swingup(sub) -> None:
    """The ``swingup`` subcommand, added to the subparsers ``sub``."""
    from ftsm_fast.realaigym.swingup import Design

    d = Design()
    p = sub.add_parser("swingup", help="design a swing-up for the pendubot or acrobot: a"
                       " trajectory (IPOPT) and its TVLQR surface schedule, as an entry folder")
    p.add_argument("robot", choices=("pendubot", "acrobot"), help="the double pendulum to swing up")
    p.add_argument("--params", type=nonempty_path, default=None, metavar="FILE.yml",
                   help="DFKI model_parameters.yml of the plant (default: the leaderboard's);"
                   " the leaderboard's torque limits apply")
    p.add_argument("--trajectory", type=nonempty_path, default=None, metavar="FILE.csv",
                   help="track this trajectory (DFKI's CSV, e.g. their iLQR swing-up) instead"
                   " of optimizing one")
    p.add_argument("--duration", type=bounded_float(0.5, 10.0, "s"), default=d.duration,
                   help=f"seconds of the swing-up (default {d.duration})")
    p.add_argument("--torque-fraction", type=bounded_float(0.0, 1.0), default=d.torque_fraction,
                   help="the trajectory's torque bound as a fraction of the limit (default"
                   f" {d.torque_fraction}): the rest is the feedback's")
    p.add_argument("--q", type=bounded_float(0.0, 1e6), nargs=4, default=None,
                   metavar=("Q1", "Q2", "Q3", "Q4"),
                   help="TVLQR state weights (default: the shipped entry's; with --tune, searched"
                   f" from {' '.join(map(str, d.Q))})")
    p.add_argument("--tune", type=bounded_int(0, 100000), default=0, metavar="TRIALS",
                   help="tune the gains and the TVLQR weights on the full protocol (Optuna,"
                   " a tuning seed the validation does not use; every trial in tune.jsonl)")
    p.add_argument("--r", type=bounded_float(0.0, 1e6), default=None,
                   help="TVLQR torque weight (default: the shipped entry's)")
    p.add_argument("--out", required=True, type=output_folder, help="the entry folder")
    p.set_defaults(func=_swingup)
