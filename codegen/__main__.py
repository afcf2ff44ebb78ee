"""Command line: ``python -m codegen {build, check-paper, fmu, mujoco-plugin, identify,
excite}``."""

from __future__ import annotations

import argparse
import json
import os
import sys

from codegen.excite import DURATION_S, HARMONICS, LIMITS, RATE_HZ
from ftsm_fast.cli import (
    bounded_float,
    bounded_int,
    finite_float,
    nonempty,
    output_file,
    output_folder,
    parser_for,
    refuse_unknown_options,
    run,
)
from ftsm_fast.validation import SpecError


def _check_paper(args: argparse.Namespace) -> int:
    from codegen.model import derive
    from codegen.paper import check_paper, errata_table
    from codegen.paper_laws import check_laws
    from ftsm_fast.descriptions import load_spec

    model = derive(load_spec("arm3"))
    records = check_paper(model) + check_laws(model)
    if args.json:
        keys = ("entry", "verdict", "printed", "derived", "note")
        print(json.dumps([{k: r[k] for k in keys} for r in records], indent=2, ensure_ascii=False))
    else:
        print(errata_table(records))
    return 0


def _build(args: argparse.Namespace) -> int:
    from codegen.build import build_many, check, default_root

    root = args.out or default_root(args.model)
    shown = os.path.relpath(root) if not os.path.relpath(root).startswith("..") else root
    if args.check:
        stale = check(args.model, args.out, name=args.name, tip=args.tip)
        if stale:
            print(f"{shown}/ is stale; rerun 'python -m codegen build'. Differing files:")
            for path in stale:
                print(f"  {path}")
            return 1
        print(f"{shown}/ is up to date")
        return 0
    from ftsm_fast.descriptions import embedded_models

    options = {"replace": args.replace, "name": args.name, "tip": args.tip, "progress": True}
    for summary in build_many([(model, options) for model in
                               ([args.model] if args.model else embedded_models())], args.out):
        print(summary, flush=True)
    return 0


def _fmu(args: argparse.Namespace) -> int:
    from codegen.fmu import build_fmu

    print(f"wrote {build_fmu(args.model, args.out)}")
    return 0


def _mujoco_plugin(args: argparse.Namespace) -> int:
    from ftsm_fast.mujoco_plugin import write

    try:
        paths = write(args.model, args.out, args.scenario, args.law, rate=args.rate)
    except ValueError as exc:  # a scenario, law or gain that does not apply to the model
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {paths['library']} and {paths['mjcf']}")
    return 0


def _identify(args: argparse.Namespace) -> int:
    from codegen.identify import identify
    from codegen.identify_report import markdown

    report = identify(args.spec, args.out)
    print(markdown(report))
    where = f"{args.out}/model" if report["model"] else "(no model: see above)"
    print(f"wrote {where}, {args.out}/report.json, {args.out}/report.md"
          f" in {report['timings_s']['total']:.1f} s")
    return 0


def _excite(args: argparse.Namespace) -> int:
    from codegen.excite import excite, write_csv
    from ftsm_fast import load_model

    model = load_model(args.model)
    exc = excite(model, duration=args.duration, harmonics=args.harmonics,
                 limits=tuple(args.limits), rate=args.rate, seed=args.seed, q0=args.q0)
    write_csv(exc, args.out)
    from codegen.excite import LIMIT_KINDS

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


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = parser_for("python -m codegen", "ftsm-codegen", __doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check-paper", help="compare the paper's printed b/h/g with the derivation")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=_check_paper)
    p = sub.add_parser("build", help="derive and emit kernels into generated/<model>/")
    p.add_argument("--model", default=None, type=nonempty,
                   help="embedded model name, or path to a planar/robot .toml or a .urdf"
                        " (default: every embedded model; with --check: every model in the"
                        " output root)")
    p.add_argument("--out", default=None, type=output_folder,
                   help="output root (default: generated/ in a source checkout for an embedded"
                        " model; ./models for a user's description or an installed generator)")
    p.add_argument("--name", default=None, type=nonempty,
                   help="a URDF's model name (default: the file's stem)")
    p.add_argument("--tip", default=None, type=nonempty,
                   help="a URDF's tip link: the chain runs from the root to it; joints off it are"
                        " held at 0 and their bodies lumped in")
    p.add_argument("--check", action="store_true",
                   help="rebuild into a temporary folder; exit 1 if the output root is stale")
    p.add_argument("--replace", action="store_true",
                   help="allow replacing a model of the same name built from another file")
    p.set_defaults(func=_build)
    p = sub.add_parser("fmu", help="package the generated C controller as an FMI 2.0 CS FMU")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built model: a built-in name or a model folder (ROOT/<name>)")
    p.add_argument("--out", default=None, type=output_folder,
                   help="output folder (default: build/fmu/)")
    p.set_defaults(func=_fmu)
    p = sub.add_parser("mujoco-plugin", help="the step kernels as a MuJoCo engine plugin"
                       " (a shared library) and the robot's MJCF with it wired in")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built model: a built-in name or a model folder (ROOT/<name>)")
    p.add_argument("--out", default="build/mujoco", type=output_folder,
                   help="output folder (default: build/mujoco/)")
    p.add_argument("--scenario", default=None, type=nonempty,
                   help="the scenario the MJCF runs: its robot, reference, gains and rate"
                        " (default: A2 for the paper's arm, track for any other)")
    p.add_argument("--law", action="append", default=None, type=nonempty,
                   help="a step kernel to compile as a plugin, repeatable; the first is wired"
                        " into the MJCF (default: the scenario's law in MuJoCo, step_locked"
                        " with a brake, step_free without)")
    p.add_argument("--rate", type=bounded_float(0.0, 1e5, "Hz"), default=None,
                   help="the controller's sample rate and MuJoCo's step rate, Hz (default: the"
                        " scenario's, 10000)")
    p.set_defaults(func=_mujoco_plugin)
    p = sub.add_parser("identify", help="identify a robot's dynamic parameters from logs: a"
                       " built model, report.json, report.md, figures")
    p.add_argument("spec", type=nonempty, help="identification spec (TOML; see"
                   " docs/identification.md)")
    p.add_argument("--out", required=True, type=output_folder,
                   help="output folder: model/, description/, report.json, report.md, figures")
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
    parser.subcommands = sub.choices
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    refuse_unknown_options(parser, parser.subcommands,
                           sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def console() -> None:
    """The ``ftsm-codegen`` console script."""
    run(main)


if __name__ == "__main__":
    console()
