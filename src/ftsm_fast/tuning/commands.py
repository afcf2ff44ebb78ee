"""``python -m ftsm_fast tune``: a controller's gains tuned over campaigns (Optuna on Dask)."""

from __future__ import annotations

import time

from ftsm_fast.campaign.commands import check_workers
from ftsm_fast.cli import bounded_int, nonempty, output_folder


def _tune(args) -> int:
    from ftsm_fast.tuning import load_tuning, run_tune

    start = time.perf_counter()
    t = load_tuning(args.spec)
    summary = run_tune(t, args.out, trials=args.trials, workers=args.workers,
                       scheduler=args.scheduler, resume=args.resume)
    for label in ("default", "best"):
        row = summary[label]
        m = row["validation"]["metrics"]
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in row["gains"].items())
        print(f"{'registry' if label == 'default' else 'tuned'}: {gains}; validation success"
              f" {m['successes']}/{m['runs']} ({100 * m['success_rate']:.1f} %, 95 % CI"
              f" {100 * m['success_lower']:.1f}–{100 * m['success_upper']:.1f} %), median total"
              f" variation of u {_shown(m['tv_u_median'])} N·m")
    timing = summary["timing"]
    print(f"wrote {args.out}/best.toml, summary.json, summary.md and"
          f" {', '.join(summary['figures'])} in {time.perf_counter() - start:.1f} s"
          f" ({timing['trials_told']} trials run, in blocks of {timing['block']})")
    return 0


def _shown(x) -> str:
    """A summary's number (None: not finite)."""
    return "inf" if x is None else f"{x:.4g}"


def _interrupted(args) -> str:
    return f"; every finished trial is in {args.out}/study.db: rerun with --resume to go on"


def add_commands(sub) -> None:
    """The ``tune`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("tune", help="tune a controller's gains over campaigns (Optuna on Dask)")
    p.add_argument("spec", type=nonempty, help="the tune spec (TOML: a campaign spec of one"
                   " controller and a [tune] table; docs/tuning.md)")
    p.add_argument("--out", required=True, type=output_folder,
                   help="folder of study.db (Optuna's SQLite storage), best.toml, the summary"
                        " and the validation campaigns")
    p.add_argument("--trials", type=bounded_int(1, 100_000), default=None,
                   help="trials in all (default: the spec's [tune] trials)")
    p.add_argument("--workers", type=bounded_int(1, 1024), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT (instead of a local cluster)")
    p.add_argument("--resume", action="store_true",
                   help="go on with the study in --out (after a kill, or for more --trials)")
    p.set_defaults(func=_tune, check=check_workers, interrupted=_interrupted)
