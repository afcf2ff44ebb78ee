"""``python -m ftsm_fast fmu`` and ``mujoco-plugin``: the controller packaged for another host."""

from __future__ import annotations

import argparse
import sys

from ftsm_fast.cli import bounded_float, nonempty, output_folder


def _fmu(args: argparse.Namespace) -> int:
    from ftsm_fast.embed.fmu import build_fmu

    print(f"wrote {build_fmu(args.model, args.out)}")
    return 0


def _mujoco_plugin(args: argparse.Namespace) -> int:
    from ftsm_fast.embed.mujoco_plugin import write

    try:
        paths = write(args.model, args.out, args.scenario, args.controllers, rate=args.rate)
    except ValueError as exc:  # a scenario, controller or gain that does not apply to the model
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {paths['library']} and {paths['mjcf']}")
    return 0


def add_commands(sub) -> None:
    """The ``fmu`` and ``mujoco-plugin`` subcommands, added to the subparsers ``sub``."""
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
    p.add_argument("--controller", "--law", dest="controllers", action="append", default=None,
                   type=nonempty,
                   help="a controller to compile as a plugin, repeatable; the first is wired"
                        " into the MJCF (default: the scenario's controller in MuJoCo,"
                        " step_locked with a brake, step_free without; --law is the same)")
    p.add_argument("--rate", type=bounded_float(0.0, 1e5, "Hz"), default=None,
                   help="the controller's sample rate and MuJoCo's step rate, Hz (default: the"
                        " scenario's, 10000)")
    p.set_defaults(func=_mujoco_plugin)
