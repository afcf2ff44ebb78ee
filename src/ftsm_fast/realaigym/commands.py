"""``python -m ftsm_fast realaigym``: a controller through RealAIGym's robustness protocol (v2)."""

from __future__ import annotations

from ftsm_fast.cli import bounded_int, nonempty, nonempty_path, output_folder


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
    p.add_argument("--params", type=nonempty_path, default=None, metavar="FILE.yml",
                   help="DFKI model_parameters.yml of the nominal plant (default: the"
                   " leaderboard's, design C.1 model 1.0 with Ir = b = cf = 0); the"
                   " leaderboard's torque limits apply")
    p.add_argument("--gains", type=nonempty_path, default=None, metavar="FILE",
                   help="a gains file ([gains.<controller>] tables) for a registry controller")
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
