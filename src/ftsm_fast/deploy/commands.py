"""``python -m ftsm_fast deploy franka``: a step kernel in a real robot's torque loop."""

from __future__ import annotations

import sys

from ftsm_fast.cli import bounded_float, bounded_int, nonempty, output_folder
from ftsm_fast.core.scenarios import TRACK
from ftsm_fast.sim.commands import gain_arguments, gain_options


def _deploy(args) -> int:
    from ftsm_fast.deploy.franka import deploy
    from ftsm_fast.deploy.franka_sim import SimulatorError
    from ftsm_fast.deploy.limits import DeployError

    controller, gains = gain_options(args)
    try:
        if args.sim and args.lockstep:
            raise DeployError("--sim and --lockstep: choose one simulated robot")
        summary = deploy(host=args.host, sim=args.sim, lockstep=args.lockstep,
                         duration=args.duration,
                         controller=controller or "step", amp=args.amp, omega=args.omega,
                         passive=args.passive, gains=gains,
                         baselines=args.baselines, model=args.model, out=args.out,
                         connect_timeout=args.connect_timeout)
    except (DeployError, SimulatorError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # libfranka's own (a connection lost between modes): no traceback
        if not type(exc).__module__.startswith("pylibfranka"):
            raise
        print(f"error: the robot: {type(exc).__name__}: {exc} (the report of what ran is in"
              f" {args.out})", file=sys.stderr)
        return 2
    from ftsm_fast.deploy.report import saturation_warnings

    print((args.out / "report.md").read_text())
    for line in saturation_warnings(summary):
        print(line, file=sys.stderr)
    print(f"report: {args.out}/report.json, report.md", file=sys.stderr)
    return 1 if any(r["faults"] for r in summary["runs"].values()) else 0


def _interrupted(args) -> str:
    return f"; the report of what ran is in {args.out}" if (args.out / "report.json").is_file() \
        else ""


def add_commands(sub) -> None:
    """The ``deploy`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("deploy", help="run a step kernel in a real robot's torque loop (or its"
                                      " simulator's)")
    p.add_argument("robot", choices=["franka"],
                   help="the robot interface: franka (libfranka's protocol, pylibfranka)")
    p.add_argument("--host", default="127.0.0.1", type=nonempty,
                   help="the robot's address (default 127.0.0.1; ignored with --sim)")
    p.add_argument("--sim", action="store_true",
                   help="start a franka-sim server on loopback for the run, and stop it after")
    p.add_argument("--lockstep", action="store_true",
                   help="no robot: the FR3 in MuJoCo in this process, advanced one cycle per"
                        " command (what a run tracks does not depend on the machine's load;"
                        " torque interface only)")
    p.add_argument("--duration", type=bounded_float(2.0, 3600.0, "s"), default=10.0,
                   help="seconds of robot time per mode, ramps included (default 10)")
    p.add_argument("--controller", default=None,
                   help="a step kernel of the model (default step: law 44, or the only table of"
                        " --gains), or a baseline: pd, impedance")
    p.add_argument("--amp", type=bounded_float(0.0, 1.0, "rad", inclusive_low=True),
                   default=None, help=f"reference amplitude (rad, default {TRACK['amp']:g})")
    p.add_argument("--omega", type=bounded_float(0.0, 20.0, "rad/s", inclusive_low=True),
                   default=None,
                   help=f"reference angular frequency (rad/s, default {TRACK['omega']:.4g})")
    p.add_argument("--passive", type=bounded_int(1, 7), default=None, metavar="JOINT",
                   help="command zero torque on this joint (1-based) and run the law on the"
                        " others (a model with that joint passive, built on first use)")
    gain_arguments(p)
    p.add_argument("--baselines", action="store_true",
                   help="also run the PD (our Coriolis compensation) and libfranka's joint"
                        " impedance on the same reference, after the controller")
    p.add_argument("--model", default=None, type=nonempty,
                   help="a built-in model or a model folder (default fr3)")
    p.add_argument("--connect-timeout", type=bounded_float(0.0, 600.0, "s"), default=60.0,
                   help="seconds to wait for the robot to answer (default 60)")
    p.add_argument("--out", default="out/deploy", type=output_folder,
                   help="folder of report.json, report.md and the figures (default out/deploy)")
    p.set_defaults(func=_deploy, interrupted=_interrupted)
