"""``python -m ftsm_fast gains``, ``mujoco``, ``fmu`` and ``mujoco-plugin``: the controller in
another host (a C header of its gains, MuJoCo as its plant or its engine plugin, an FMU)."""

from __future__ import annotations

import argparse
import json
import re
import sys

from ftsm_fast.cli import (
    bounded_float,
    c_identifier,
    nonempty,
    nonempty_path,
    output_file,
    output_folder,
)
from ftsm_fast.core.outputs import json_text
from ftsm_fast.core.scenarios import SCENARIOS
from ftsm_fast.sim.commands import (
    DURATION,
    check_plot_out,
    check_track_options,
    track_arguments,
    track_options,
)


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


def _gains(args) -> int:
    from ftsm_fast.core.gains import gain_vector, gains_for
    from ftsm_fast.core.loader import load_model

    model = load_model(args.model)
    controller, values = gains_for(args.file, args.controller)
    vector = gain_vector(model, controller, values)
    order = model.controllers[controller].gain_vector
    if args.header is None:
        print(json_text({"model": model.name, "controller": controller,
                         "gain_vector": dict(zip(order, vector.tolist(), strict=True))}), end="")
        return 0
    macro = re.sub(r"\W", "_", f"{model.name}_{controller}").upper()
    text = (f"/* Gains of {controller} for model {model.name} from {args.file.name}, in the order"
            f" of {macro}_GAINS_DEFAULT ({model.name}_model.h): {', '.join(order)}. Written by"
            f" `python -m ftsm_fast gains`; checked against the registry's ranges. */\n"
            f"#ifndef {macro}_GAINS_{args.name}_H\n#define {macro}_GAINS_{args.name}_H\n"
            f"#define {macro}_GAINS_{args.name} {{{', '.join(repr(float(x)) for x in vector)}}}\n"
            f"#endif\n")
    args.header.write_text(text)
    print(f"wrote {args.header}", file=sys.stderr)
    return 0


def _mujoco(args) -> int:
    from ftsm_fast.embed.mujoco_sim import compare

    cmp = compare(args.scenario, args.duration, controller=args.controller, model=args.model,
                  track_options=track_options(args))
    run, ours = cmp.pop("run"), cmp.pop("ours")
    print(json.dumps(cmp, indent=1, ensure_ascii=False))
    if args.plot:
        from ftsm_fast.sim.plots import mujoco_figure

        print("figure:", args.out / mujoco_figure(dict(cmp, run=run), ours, args.out))
    return 0


def _check_mujoco(args, sub) -> None:
    check_plot_out(args, sub)
    check_track_options(args, sub)


def add_gains(sub) -> None:
    """The ``gains`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("gains", help="check a gains file against a model; print its gain vector"
                                     " or write it as a C header")
    p.add_argument("file", type=nonempty_path, help="a gains file (tune's best.toml)")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    p.add_argument("--controller", default=None,
                   help="the table to read (default: the file's only one)")
    p.add_argument("--header", default=None, type=output_file, metavar="FILE.h",
                   help="write #define <MODEL>_<CONTROLLER>_GAINS_<NAME> {...} in the step's"
                        " gain-vector order")
    p.add_argument("--name", default="TUNED", type=c_identifier,
                   help="the macro's last part (default TUNED)")
    p.set_defaults(func=_gains)


def add_mujoco(sub) -> None:
    """The ``mujoco`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("mujoco", help="run a scenario in MuJoCo with our step as controller")
    p.add_argument("scenario", choices=[*SCENARIOS, "track"],
                   help="A1, A2 (brake locked in MuJoCo) or B (no brake) of arm3, or track of any"
                        " model")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    track_arguments(p)
    p.add_argument("--controller", default=None,
                   help="step kernel (default: step_locked for A, step_free for B)")
    p.add_argument("--duration", type=DURATION, default=4.0, help="seconds (default 4)")
    p.add_argument("--plot", action="store_true", help="write a PNG of the tracking")
    p.add_argument("--out", default=None, help="folder for --plot (default out/mujoco)")
    p.set_defaults(func=_mujoco, check=_check_mujoco)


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
