"""``python -m ftsm_fast campaign``: a Monte-Carlo robustness campaign on Dask."""

from __future__ import annotations

import time

from ftsm_fast.cli import bounded_int, nonempty, output_folder


def _campaign(args) -> int:
    from ftsm_fast.campaign import load_campaign, run_campaign

    start = time.perf_counter()
    c = load_campaign(args.spec)
    summary = run_campaign(c, args.out, workers=args.workers, scheduler=args.scheduler,
                           batch_size=args.batch_size)
    for g in summary["groups"]:
        level = "" if g["level"] is None else f" {c.sweep_field} = {g['level']:g}:"
        lo, hi = g["wilson95"]
        print(f"{g['controller']}:{level} success {g['successes']}/{g['runs']}"
              f" ({100 * g['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}–{100 * hi:.1f} %),"
              f" median RMS {g['metrics']['rms_error']['p50'] or float('nan'):.3g} rad")
    t = summary["timing"]
    memory = (f"; peak memory of a worker {t['worker_max_rss_mib']:.0f} MiB"
              if "worker_max_rss_mib" in t else "")
    print(f"wrote {args.out}/runs.parquet, summary.json, summary.md and"
          f" {', '.join(summary['figures'])} in {time.perf_counter() - start:.1f} s"
          f" ({t['runs_executed']} runs executed{memory})")
    return 0


def replay(args):
    """``simulate --replay DIR RUN_ID``: the run RUN_ID of the campaign in DIR exactly as the
    campaign ran it, and its row of the campaign's table (metrics from this replay)."""
    from ftsm_fast.campaign import replay_settings, trajectory_row
    from ftsm_fast.sim.experiments import run_scenario

    folder, run_id = args.replay
    c, controller, level, params, real = replay_settings(folder, run_id)
    run = run_scenario(c.scenario, controller=controller, plant=c.plant, rate=c.rate,
                       substeps=c.substeps, duration=c.duration, model=c.model,
                       track_options=c.track or None, realism=real, plant_params=params,
                       gains=c.gains.get(controller))
    run.settings.update(replay=run_id, plant_params=dict(zip(run.model.param_names,
                                                            params.tolist(), strict=True)))
    return run, trajectory_row(c, run)


def _interrupted(args) -> str:
    return (f"; the finished batches are in {args.out}/batches: rerun the same command to"
            " resume")


def check_workers(args, sub) -> None:
    """``--workers`` starts a local cluster: not with ``--scheduler``."""
    if args.workers and args.scheduler:
        sub.error("argument --workers: the workers of --scheduler are started by hand")


def add_commands(sub) -> None:
    """The ``campaign`` subcommand, added to the subparsers ``sub``; and ``simulate --replay``
    (a campaign's run replayed), added to ``simulate``."""
    if "simulate" in sub.choices:
        sub.choices["simulate"].set_defaults(replay_run=replay)
    p = sub.add_parser("campaign", help="run a Monte-Carlo robustness campaign on Dask")
    p.add_argument("spec", type=nonempty, help="the campaign spec (TOML; docs/campaigns.md)")
    p.add_argument("--out", required=True, type=output_folder,
                   help="folder of the results; rerunning into it resumes")
    p.add_argument("--workers", type=bounded_int(1, 1024), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT (instead of a local cluster)")
    p.add_argument("--batch-size", type=bounded_int(1, 10**6), default=None,
                   help="runs per task (default: about 2 s of work, from a measured run)")
    p.set_defaults(func=_campaign, check=check_workers, interrupted=_interrupted)
