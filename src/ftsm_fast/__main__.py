"""Command line: ``python -m ftsm_fast {reproduce, simulate, campaign, tune, gains, mujoco,
deploy, list, fmu, mujoco-plugin, identify, excite}``.

Each layer holds its own commands (``<layer>/commands.py``: the handler, its options and the
checks argparse cannot make); this module assembles them and runs one.
"""

from __future__ import annotations

import argparse
import sys

from ftsm_fast.campaign import commands as campaign_commands
from ftsm_fast.cli import parser_for, refuse_unknown_options, run
from ftsm_fast.core.gains import GainError
from ftsm_fast.core.validation import SpecError
from ftsm_fast.deploy import commands as deploy_commands
from ftsm_fast.embed import commands as embed_commands
from ftsm_fast.identify import commands as identify_commands
from ftsm_fast.paper import commands as paper_commands
from ftsm_fast.realaigym import commands as realaigym_commands
from ftsm_fast.sim import commands as sim_commands
from ftsm_fast.sim.simulate import SimulationError
from ftsm_fast.tuning import commands as tuning_commands


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (argument types validate values before any work)."""
    parser = parser_for("python -m ftsm_fast", "ftsm-fast", __doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    paper_commands.add_commands(sub)
    sim_commands.add_simulate(sub)
    campaign_commands.add_commands(sub)
    tuning_commands.add_commands(sub)
    embed_commands.add_gains(sub)
    embed_commands.add_mujoco(sub)
    deploy_commands.add_commands(sub)
    sim_commands.add_list(sub)
    embed_commands.add_commands(sub)
    identify_commands.add_commands(sub)
    realaigym_commands.add_commands(sub)
    realaigym_commands.add_swingup(sub)
    parser.subcommands = sub.choices  # for errors raised after parsing, in argparse's form
    return parser


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and check the arguments (each command's own checks, e.g. the plot folder, before
    any run)."""
    parser = build_parser()
    refuse_unknown_options(parser, parser.subcommands,
                           sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(argv)
    if getattr(args, "check", None):
        args.check(args, parser.subcommands[args.command])
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    try:
        return args.func(args)
    except (ValueError, SpecError, GainError, SimulationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # what a rerun resumes from, in the command's words
        hint = args.interrupted(args) if getattr(args, "interrupted", None) else ""
        print(f"interrupted{hint}", file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:  # an optional engine (MuJoCo) that is not installed
        print(f"error: this command needs the package '{exc.name}', which is not installed"
              f" (pip install {exc.name})", file=sys.stderr)
        return 2


def console() -> None:
    """The ``ftsm-fast`` console script."""
    run(main)


if __name__ == "__main__":
    console()
