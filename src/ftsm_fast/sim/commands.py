"""``python -m ftsm_fast simulate`` and ``list``, and the options every command that runs a
scenario shares (the track reference, realism, gains and gains files, the figures' folder)."""

from __future__ import annotations

import argparse
import re
import sys

from ftsm_fast.cli import (
    bounded_float,
    bounded_int,
    finite_float,
    name_factor,
    nonempty,
    nonempty_path,
    output_file,
    output_folder,
)
from ftsm_fast.core.gains import GainError
from ftsm_fast.core.outputs import json_text
from ftsm_fast.core.scenarios import DEFAULTS, MAX_RATE, MAX_SUBSTEPS, SCENARIOS, SWITCHING, TRACK
from ftsm_fast.sim.realism import REALISM_OPTIONS

#: Argument types of a run's duration and controller rate.
DURATION = bounded_float(0.0, 1e5, "s")
RATE = bounded_float(0.0, MAX_RATE, "Hz")


def track_options(args) -> dict:
    """The track scenario's options given on the command line."""
    return {k: getattr(args, k) for k in ("amp", "omega", "home") if getattr(args, k) is not None}


def track_arguments(p) -> None:
    p.add_argument("--amp", type=bounded_float(0.0, 1e3, inclusive_low=True), default=None,
                   help=f"track: amplitude, rad or m (default {TRACK['amp']:g})")
    p.add_argument("--omega", type=bounded_float(0.0, 1e4, inclusive_low=True), default=None,
                   help=f"track: angular frequency, rad/s (default {TRACK['omega']:.4g})")
    p.add_argument("--home", type=finite_float, nargs="+", default=None,
                   help="track: home posture, one value per joint (default 0)")


def torque_limit(text: str):
    """--torque-limit: one number for every active joint, or 'effort' (the robot file's)."""
    if text == "effort":
        return text
    return bounded_float(0.0, 1e6, "N·m")(text)


def realism_arguments(p) -> None:
    """The realism flags of ``simulate`` (:func:`ftsm_fast.sim.realism.realism`; all off by
    default)."""
    from ftsm_fast.sim.realism import MAX_DELAY, VELOCITY

    g = p.add_argument_group("realism (sensors and actuators; all off by default)")
    g.add_argument("--torque-limit", type=torque_limit, nargs="+", default=None,
                   metavar="N|effort",
                   help="saturate the joint torques at ±N: one number for every joint's"
                        " actuator (the passive joint's too, before a failure), one per active"
                        " joint or one per joint; or 'effort' (the robot file's limits)")
    g.add_argument("--lag", type=bounded_float(0.0, 10.0, "s", inclusive_low=True),
                   default=0.0, help="first-order actuator time constant, s")
    g.add_argument("--noise-q", type=bounded_float(0.0, 10.0, "rad", inclusive_low=True),
                   default=0.0, help="σ of the Gaussian noise on the measured q, rad")
    g.add_argument("--noise-qd", type=bounded_float(0.0, 100.0, "rad/s", inclusive_low=True),
                   default=0.0, help="σ of the Gaussian noise on the measured q̇, rad/s")
    g.add_argument("--quantization", type=bounded_float(0.0, 1.0, "rad", inclusive_low=True),
                   default=0.0, help="encoder resolution, rad")
    g.add_argument("--delay", type=bounded_int(0, MAX_DELAY), default=0,
                   help="measurement delay, samples")
    g.add_argument("--velocity", choices=VELOCITY, default="direct",
                   help="q̇ measured directly or by backward difference of the measured q")
    g.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=0,
                   help="seed of the noise")
    g.add_argument("--failure-joint", type=bounded_int(1, 1000), default=None,
                   help="the model's passive joint (1-based) driven until --failure-time, then"
                        " its actuator fails (locked by its brake, if it has one)")
    g.add_argument("--failure-time", type=bounded_float(0.0, 1e5, "s"), default=None,
                   help="when the actuator fails, s")
    g.add_argument("--detection-delay", type=bounded_float(0.0, 1e5, "s", inclusive_low=True),
                   default=None, help="from the failure until the run's controller takes over"
                                      " from the fully actuated law, s (default 0)")


#: The realism flags: every realism option (:data:`ftsm_fast.sim.realism.REALISM_OPTIONS`).
REALISM_FLAGS = REALISM_OPTIONS


def realism_options(args) -> dict:
    """The realism options given on the command line (``--torque-limit``: one value or 'effort'
    as itself, several as a list)."""
    options = {k: getattr(args, k) for k in REALISM_FLAGS if getattr(args, k) is not None}
    limit = options.get("torque_limit")
    if limit is not None:
        if "effort" in limit and len(limit) > 1:
            raise ValueError("--torque-limit: 'effort' stands alone (the robot file's limits)")
        options["torque_limit"] = limit[0] if len(limit) == 1 else limit
    return options


def _pairs(values: list[float] | None) -> list[list[float]] | None:
    """``--joint-friction``'s flat list as pairs (an odd count is the loop's error, naming
    it)."""
    if values is None:
        return None
    if len(values) % 2:
        raise ValueError(f"--joint-friction: give a pair b cf per joint, got {len(values)}"
                         " numbers")
    return [values[i:i + 2] for i in range(0, len(values), 2)]


def gain_options(args) -> tuple[str | None, dict | None]:
    """(controller, gains) of ``--gains FILE`` (a gains file: the table of --controller, or its
    only table) and ``--gain NAME=VALUE`` (one gain each, over the file's): the one spelling of
    gains on every command."""
    controller, gains = args.controller, None
    if args.gains is not None:
        from ftsm_fast.core.gains import gains_for

        controller, gains = gains_for(args.gains, args.controller)
    names = [name for name, _ in args.gain]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"--gain: {', '.join(twice)} given more than once")
    if args.gain:
        gains = {**(gains or {}), **dict(args.gain)}
    return controller, gains


def gain_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gains", default=None, type=nonempty_path, metavar="FILE",
                   help="a gains file ([gains.<controller>] tables, as tune's best.toml writes):"
                        " the table of --controller, or the file's only table (whose"
                        " controller then runs)")
    p.add_argument("--gain", action="append", type=name_factor(-1e9, 1e9, "value"), default=[],
                   metavar="NAME=VALUE", help="one gain of the controller (the registry's"
                   " names: python -m ftsm_fast list), over --gains; repeatable")


def _tuned_settings(args, duration):
    """A tuned gains file's ``[tuned]`` settings for what the command line left out (rate,
    duration, plant, substeps), said on stderr; a warning for each it sets otherwise, and for
    another scenario or model. Returns the duration to run."""
    from ftsm_fast.core.gains import read_tuned

    tuned = read_tuned(args.gains)
    used, other = [], []
    for key in ("rate", "plant", "substeps", "duration"):
        if key not in tuned:
            continue
        given = duration if key == "duration" else getattr(args, key)
        if given is None:
            if key == "duration":
                duration = tuned[key]
            else:
                setattr(args, key, tuned[key])
            used.append(f"{key} {tuned[key]}")
        elif given != tuned[key]:
            other.append(f"{key} {given} (tuned at {tuned[key]})")
    for key, given in (("scenario", args.scenario), ("model", args.model)):
        if key in tuned and str(tuned[key]) != str(given):
            other.append(f"{key} {given} (tuned on {tuned[key]})")
    if used:
        print(f"{args.gains}: running at the tuned settings: {', '.join(used)}",
              file=sys.stderr)
    if other:
        print(f"warning: {args.gains}: these gains were tuned at other settings than this run's:"
              f" {', '.join(other)}", file=sys.stderr)
    return duration


def _simulate(args) -> int:
    from ftsm_fast.sim.experiments import run_scenario
    from ftsm_fast.sim.metrics import measure

    row = None
    if args.replay:
        run, row = args.replay_run(args)  # the campaign layer's (campaign/commands.py)
    else:
        track = track_options(args)
        duration = args.duration
        if duration is None and args.scenario == "track":
            duration = TRACK["duration"]
        controller, gains = gain_options(args)
        if args.gains is not None:
            duration = _tuned_settings(args, duration)
        try:
            run = run_scenario(args.scenario, controller=controller,
                               switching=args.switching, plant=args.plant, rate=args.rate,
                               substeps=args.substeps, duration=duration, width=args.width,
                               delta_dot_mode=args.delta_dot,
                               plant_scale=dict(args.plant_scale), model=args.model,
                               track_options=track, realism=realism_options(args),
                               gains=gains, reference=args.reference, q0=args.q0,
                               qd0=args.qd0, joint_friction=_pairs(args.joint_friction))
        except GainError as exc:
            if args.gains is None:
                raise
            raise GainError(f"{args.gains} (or --gain): {exc}") from None
    result = dict(measure(run), settings=run.settings)
    if row is not None:
        result["campaign_row"] = row  # the campaign table's metrics, from this replay
    print(json_text(result, default=float), end="")
    if args.save:
        from ftsm_fast.sim.records import save

        save(run.traj, args.save, dict(run.settings, model=run.model.name,
                                       scenario=run.scenario.name), every=args.save_every)
        size = args.save.stat().st_size
        rows = -(-len(run.traj.t) // args.save_every)
        print(f"signals: {args.save} ({rows} samples, {size / 1e6:.3g} MB"
              + ("; --save-every N keeps every N-th" if size > 20e6 and args.save_every == 1
                 else "") + ")", file=sys.stderr)
    if args.plot:
        from ftsm_fast.sim.plots import scenario_figures

        print("figures:", ", ".join(scenario_figures(run, args.out)), "in", args.out,
              file=sys.stderr)  # stdout stays one JSON document
    return 0


def _list(args) -> int:
    from ftsm_fast.core.loader import load_model
    from ftsm_fast.core.scenarios import fits, track

    model = load_model(args.model)
    why = model.manifest.get("passive_source")
    print(f"{model.name}: joints {model.joint_summary()}"
          + (f" (passive by {why})" if why else ""))
    print(f"scenarios of {model.name} (m = {model.m}, active joints"
          f" {[i + 1 for i in model.active]}):")
    for k, v in SCENARIOS.items():
        if fits(v, model.m, model.n):
            print(f"  {k}: {v.title} ({v.figures})")
    sc = track(model.m, model.active, tuple(model.manifest["brake"]))
    law = "law 58 (step_free)" if sc.free else "law 44 (step)"
    print(f"  track: {sc.title} from rest at home = 0; {law} on the {sc.plant} plant;"
          f" options --amp, --omega, --home; {TRACK['duration']:g} s")
    print(f"controllers of {model.name} (gains: name = default):")
    for name, c in model.controllers.items():
        gains = ", ".join(f"{g.name} = {g.default:.6g}" for g in c.gains)
        print(f"  {name}: {c.doc}; assumes the {c.assumes} plant\n    {gains}")
    return 0


def check_plot_out(args, sub) -> None:
    """``--out`` only with ``--plot``; the figures' folder checked before any run."""
    if args.out is not None and not args.plot:
        sub.error("argument --out: only used with --plot")
    if args.plot:
        default = f"out/{args.command}"
        if getattr(args, "replay", None):  # a replay's figures never overwrite a run's
            default = "out/replay/" + re.sub(r"[^A-Za-z0-9_.]+", "-", args.replay[1])
        try:
            args.out = output_folder(args.out if args.out is not None else default)
        except argparse.ArgumentTypeError as exc:
            sub.error(f"argument --out: {exc}")


def check_track_options(args, sub) -> None:
    """``--amp``, ``--omega``, ``--home`` only with scenario track."""
    track_only = [f"--{k}" for k in ("amp", "omega", "home") if getattr(args, k) is not None]
    if track_only and args.scenario != "track":
        sub.error(f"argument {track_only[0]}: only used with scenario 'track'")


def _check_simulate(args, sub) -> None:
    """What argparse cannot check of ``simulate``: the figures' folder, the file format, the
    track-only options, what a replay takes from its campaign, the plant scales."""
    check_plot_out(args, sub)
    if args.save is not None:
        from ftsm_fast.sim.records import FORMATS

        if args.save.suffix not in FORMATS:
            sub.error(f"argument --save: {args.save}: the format is chosen by the suffix, one"
                      f" of {', '.join(FORMATS)}")
    check_track_options(args, sub)
    if args.replay is not None:
        given = [f"--{k.replace('_', '-')}" for k, v in vars(args).items()
                 if k not in ("command", "func", "check", "interrupted", "replay_run", "replay",
                              "plot", "out",
                              "switching", "model", "plant_scale", "save", "save_every", "gain",
                              *REALISM_FLAGS)
                 and v is not None]
        given += ["--gain"] if args.gain else []
        given += [f"--{k.replace('_', '-')}" for k in REALISM_FLAGS
                  if getattr(args, k) != sub.get_default(k)]
        if args.plant_scale or args.model != "arm3" or args.switching is not None:
            given.append("--plant-scale/--model/--switching")
        if given:
            sub.error(f"argument --replay: takes every setting from the campaign; drop"
                      f" {', '.join(given)}")
    elif args.scenario is None:
        sub.error("the following arguments are required: scenario (or --replay DIR RUN_ID)")
    names = [name for name, _ in args.plant_scale]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        sub.error(f"argument --plant-scale: {', '.join(twice)} given more than once")
    if args.switching is not None and args.gains is not None:
        sub.error("argument --switching: a gains file names its controller; give"
                  " --controller to pick one of its tables")
    if args.switching is not None and (args.controller or args.scenario is None or (
            args.scenario in SCENARIOS and SCENARIOS[args.scenario].free)):
        sub.error("argument --switching: picks the law-44 step of a braked scenario; with"
                  " --controller (or for scenario B) name the kernel itself")


def add_simulate(sub) -> None:
    """The ``simulate`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("simulate", help="run one scenario",
                       usage="python -m ftsm_fast simulate [-h] {A1,A2,B,track} [options]\n"
                             "       python -m ftsm_fast simulate --replay DIR RUN_ID"
                             " [--plot] [--out OUT]")
    p.add_argument("scenario", choices=[*SCENARIOS, "track"], nargs="?",
                   help="A1, A2, B (the paper's arm) or track (any model); required unless"
                        " --replay")
    p.add_argument("--replay", nargs=2, metavar=("DIR", "RUN_ID"), default=None,
                   help="re-run run RUN_ID (CONTROLLER/LEVEL/RUN, as in summary.json) of the"
                        " campaign in DIR exactly; no other run option applies")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    track_arguments(p)
    p.add_argument("--controller", default=None, help="step kernel (default: the scenario's;"
                   " see 'list')")
    p.add_argument("--switching", default=None, choices=list(SWITCHING),
                   help="the switching function of law 44 in a braked scenario: sign (the"
                        " paper's), sat or tanh (a boundary layer of --width), implicit"
                        " (default: sign on A1 and A2, implicit on track; picks step, step_sat,"
                        " step_tanh or step_implicit)")
    p.add_argument("--plant", default=None, choices=["paper", "locked", "free"],
                   help="the simulated arm: paper (the paper's model of a braked joint,"
                        " eqs. 88-91), locked (the braked joint truly rigid), free (no brake);"
                        " default: the scenario's")
    p.add_argument("--rate", type=RATE, default=None,
                   help=f"controller rate, Hz (default {DEFAULTS['rate']:g})")
    p.add_argument("--substeps", type=bounded_int(1, MAX_SUBSTEPS), default=None,
                   help=f"RK4 steps per sample (default {DEFAULTS['substeps']})")
    p.add_argument("--duration", type=DURATION, default=None,
                   help=f"seconds (default {DEFAULTS['duration']:g}; track"
                        f" {TRACK['duration']:g})")
    p.add_argument("--width", type=bounded_float(0.0, 1e6), default=None,
                   help="sat/tanh boundary-layer width (default: the registry's, see 'list')")
    p.add_argument("--delta-dot", type=int, default=None, choices=[0, 1],
                   help="δ̇ estimate: 0 → δ̇ := 0 (default), 1 → backward difference")
    p.add_argument("--plant-scale", nargs="*", metavar="NAME=FACTOR", default=[],
                   type=name_factor(1e-3, 1e3),
                   help="scale plant parameters, e.g. m_l2=1.2, factors in [0.001, 1000]"
                        " (the controller keeps the nominal ones)")
    p.add_argument("--joint-friction", type=finite_float, nargs="+", default=None,
                   metavar="B_CF", help="the plant's per-joint friction b q̇ + cf atan(100 q̇)"
                   " (DFKI's double-pendulum law), b1 cf1 b2 cf2 …, a pair per joint, either"
                   " sign; besides the global f_d, f_s")
    gain_arguments(p)
    p.add_argument("--reference", default=None, type=nonempty_path, metavar="FILE",
                   help="track a reference from a CSV file instead of the scenario's sines:"
                        " time, pos<i> or q<i>, vel<i> or qd<i> (acc<i> or qdd<i> optional) of"
                        " every joint (DFKI's trajectory format; ftsm_fast excite's); the run"
                        " starts at its first sample")
    p.add_argument("--q0", type=finite_float, nargs="+", default=None, metavar="Q",
                   help="the initial positions, one per joint (default: the scenario's, or the"
                        " reference's first sample)")
    p.add_argument("--qd0", type=finite_float, nargs="+", default=None, metavar="QD",
                   help="the initial velocities, one per joint (default: at rest, or the"
                        " reference's first sample)")
    realism_arguments(p)
    p.add_argument("--save", default=None, type=output_file, metavar="FILE",
                   help="write every recorded signal with its unit: FILE.npz, FILE.csv or"
                        " FILE.parquet (the run's settings in its metadata)")
    p.add_argument("--save-every", type=bounded_int(1, 10**9), default=1, metavar="N",
                   help="with --save: keep every N-th sample (default 1: all; A1's 10 s at"
                        " 10 kHz is 1e5 rows, about 70 MB as CSV)")
    p.add_argument("--plot", action="store_true", help="write the figures")
    p.add_argument("--out", default=None, help="folder for --plot (default out/simulate; a"
                   " replay's: out/replay/CONTROLLER-LEVEL-RUN)")
    p.set_defaults(func=_simulate, check=_check_simulate)


def add_list(sub) -> None:
    """The ``list`` subcommand, added to the subparsers ``sub``."""
    p = sub.add_parser("list", help="list the scenarios and the controllers with their gains")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    p.set_defaults(func=_list)
