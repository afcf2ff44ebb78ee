"""``python -m ftsm_fast identify`` and ``excite``: a model's parameters from logs, and the
trajectory to record them on."""

from __future__ import annotations

import argparse
import sys

from ftsm_fast.cli import (
    bounded_float,
    bounded_int,
    finite_float,
    nonempty,
    output_file,
    output_folder,
)
from ftsm_fast.identify.excite import DURATION_S, HARMONICS, LIMIT_KINDS, LIMITS, RATE_HZ


def _identify(args: argparse.Namespace) -> int:
    from ftsm_fast.identify.crossval import progress
    from ftsm_fast.identify.pipeline import identify
    from ftsm_fast.identify.report import markdown

    report = identify(args.spec, args.out, cv=args.cv, compare=args.compare, log=progress)
    print(markdown(report))
    where = f"{args.out}/model" if report["model"] else "(no model: see above)"
    print(f"wrote {where}, {args.out}/report.json, {args.out}/report.md"
          f" in {report['timings_s']['total']:.1f} s")
    return 0


def _excite(args: argparse.Namespace) -> int:
    from ftsm_fast.core.loader import load_model
    from ftsm_fast.identify.excite import excite, write_csv

    model = load_model(args.model)
    exc = excite(model, duration=args.duration, harmonics=args.harmonics,
                 limits=tuple(args.limits), rate=args.rate, seed=args.seed, q0=args.q0)
    write_csv(exc, args.out)
    print(f"wrote {args.out}: {len(exc.time)} samples of {model.m} joints over"
          f" {args.duration:g} s; condition number of the column-scaled base regressor"
          f" {exc.cond:.4g}")
    if exc.unexcited:
        why = ("the passive joints are held at q0: identify those from logs where they move"
               if model.passive else "more --harmonics or a longer --duration may excite them")
        print(f"warning: {exc.unexcited} base parameters are not excited by this trajectory"
              f" (their columns depend on the others'; the condition number is over the rest):"
              f" {why}", file=sys.stderr)
    names = [j["name"] for j in model.manifest["joints"]]
    print("largest share of each limit used (1 = at the limit; passive joints held at q0):")
    for kind in LIMIT_KINDS:
        print(f"  {kind:<12} " + "  ".join(
            f"{n} {'—' if x is None else f'{x:.2f}'}"
            for n, x in zip(names, exc.margins[kind], strict=True)))
    return 0


def add_commands(sub) -> None:
    """The ``identify`` and ``excite`` subcommands, added to the subparsers ``sub``."""
    p = sub.add_parser("identify", help="identify a robot's dynamic parameters from logs: a"
                       " built model, report.json, report.md, figures")
    p.add_argument("spec", type=nonempty, help="identification spec (TOML; see"
                   " docs/identification.md)")
    p.add_argument("--out", required=True, type=output_folder,
                   help="output folder: model/, description/, report.json, report.md, figures")
    p.add_argument("--cv", action="store_true",
                   help="choose the filter cut-off, the Coulomb columns' filtering, the estimator"
                        " and the torque offsets by leave-one-log-out cross-validation over the"
                        " spec's [cv] grid (writes cv.json, cv.md)")
    p.add_argument("--compare", choices=("dfki",), default=None,
                   help="dfki: also refit DFKI's identification (their double_pendulum package)"
                        " in every fold and score it and the spec's 'dfki' parameter file on"
                        " the same held-out samples, torque and free simulation")
    p.set_defaults(func=_identify)
    p = sub.add_parser("excite", help="an exciting trajectory (Fourier series per joint) that"
                       " minimises the base regressor's condition number, as a CSV")
    p.add_argument("model", type=nonempty,
                   help="a built model: a built-in name or a model folder (ROOT/<name>)")
    p.add_argument("--out", required=True, type=output_file, help="the CSV to write")
    p.add_argument("--duration", type=bounded_float(0.0, 3600.0, "s"), default=DURATION_S,
                   help=f"period of the trajectory, s (default {DURATION_S:g})")
    p.add_argument("--harmonics", type=bounded_int(2, 20), default=HARMONICS,
                   help=f"Fourier harmonics per joint (default {HARMONICS})")
    p.add_argument("--limits", type=bounded_float(0.0, 1e6), nargs=3, default=list(LIMITS),
                   metavar=("Q", "QD", "QDD"),
                   help="bounds on q − q0 (rad), q̇ (rad/s) and q̈ (rad/s²), in absolute value"
                        " (default"
                        f" {' '.join(f'{x:g}' for x in LIMITS)})")
    p.add_argument("--q0", type=finite_float, nargs="+", default=None, metavar="Q",
                   help="the rest position, one per joint (default: the middle of each joint's"
                        " limits; 0 where it has none)")
    p.add_argument("--rate", type=bounded_float(0.0, 1e5, "Hz"), default=RATE_HZ,
                   help=f"sample rate of the CSV, Hz (default {RATE_HZ:g})")
    p.add_argument("--seed", type=bounded_int(0, 2**31 - 1), default=0,
                   help="seed of the random starts (default 0)")
    p.set_defaults(func=_excite)
