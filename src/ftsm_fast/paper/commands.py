"""``python -m ftsm_fast reproduce``: Section IV's scenarios and studies."""

from __future__ import annotations

import time

from ftsm_fast.cli import output_folder
from ftsm_fast.core.scenarios import DEFAULTS
from ftsm_fast.sim.commands import DURATION


def _reproduce(args) -> int:
    from ftsm_fast.paper.reproduce import reproduce, summary_table

    start = time.perf_counter()
    summary = reproduce(args.out, progress=lambda msg: print(msg, flush=True),
                        duration=args.duration)
    print(summary_table(summary))
    for name, r in summary["scenarios"].items():
        for note in r["notes"]:
            print(f"{name}: {note}")
    print(f"wrote {args.out}/summary.json and figures in {time.perf_counter() - start:.1f} s")
    return 0


def add_commands(sub) -> None:
    """The ``reproduce`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("reproduce", help="run Section IV's scenarios and studies")
    p.add_argument("--out", default="out", type=output_folder,
                   help="folder for figures and summary.json (default out)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help=f"seconds per run (default {DEFAULTS['duration']:g})")
    p.set_defaults(func=_reproduce)
