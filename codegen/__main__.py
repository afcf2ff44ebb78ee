"""Command line of the generator: ``python -m codegen {build, check-paper}``.

``fmu``, ``mujoco-plugin``, ``identify`` and ``excite`` run on built models: they are commands of
``python -m ftsm_fast``, and ``python -m codegen NAME …`` hands over to it (a child process:
the generator imports no runtime module)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from ftsm_fast.cli import (
    nonempty,
    output_folder,
    parser_for,
    refuse_unknown_options,
    run,
)
from ftsm_fast.core.validation import SpecError


def _check_paper(args: argparse.Namespace) -> int:
    from codegen.model import derive
    from codegen.paper import check_paper, errata_table
    from codegen.paper_laws import check_laws
    from ftsm_fast.describe.descriptions import load_spec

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
    from ftsm_fast.describe.descriptions import embedded_models

    options = {"replace": args.replace, "name": args.name, "tip": args.tip, "progress": True,
               "if_stale": args.if_stale}
    for summary in build_many([(model, options) for model in
                               ([args.model] if args.model else embedded_models())], args.out):
        print(summary, flush=True)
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
    p.add_argument("--if-stale", action="store_true",
                   help="leave a model built from the same files by the same generator as it is")
    p.set_defaults(func=_build)
    for name in ALIASES:
        p = sub.add_parser(name, add_help=False, help=f"the same as python -m ftsm_fast {name}")
        p.add_argument("rest", nargs=argparse.REMAINDER)
    parser.subcommands = sub.choices
    return parser


#: The commands of ``python -m ftsm_fast`` this command line hands over to it.
ALIASES = ("fmu", "mujoco-plugin", "identify", "excite")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in ALIASES:
        import subprocess

        return subprocess.call([sys.executable, "-m", "ftsm_fast", *argv])
    parser = build_parser()
    refuse_unknown_options(parser, parser.subcommands, argv)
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
