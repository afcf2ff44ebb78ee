"""Command line: ``python -m ftsm_fast {reproduce, simulate, campaign, tune, gains, mujoco,
mujoco-plugin, fmu, deploy, identify, excite, list}``."""

from __future__ import annotations

import argparse
import json
import re
import sys
import time

from ftsm_fast.cli import (
    bounded_float,
    bounded_int,
    c_identifier,
    finite_float,
    name_factor,
    nonempty,
    nonempty_path,
    output_file,
    output_folder,
    parser_for,
    refuse_unknown_options,
    run,
)
from ftsm_fast.core.gains import GainError
from ftsm_fast.core.outputs import json_text
from ftsm_fast.core.scenarios import DEFAULTS, MAX_RATE, MAX_SUBSTEPS, SCENARIOS, SWITCHING, TRACK
from ftsm_fast.core.validation import SpecError
from ftsm_fast.embed.commands import add_commands as embed_commands
from ftsm_fast.identify.commands import add_commands as identify_commands
from ftsm_fast.sim.realism import REALISM_OPTIONS
from ftsm_fast.sim.simulate import SimulationError

DURATION = bounded_float(0.0, 1e5, "s")
RATE = bounded_float(0.0, MAX_RATE, "Hz")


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


def _track_options(args) -> dict:
    """The track scenario's options given on the command line."""
    return {k: getattr(args, k) for k in ("amp", "omega", "home") if getattr(args, k) is not None}


def _track_arguments(p) -> None:
    p.add_argument("--amp", type=bounded_float(0.0, 1e3, inclusive_low=True), default=None,
                   help=f"track: amplitude, rad or m (default {TRACK['amp']:g})")
    p.add_argument("--omega", type=bounded_float(0.0, 1e4, inclusive_low=True), default=None,
                   help=f"track: angular frequency, rad/s (default {TRACK['omega']:.4g})")
    p.add_argument("--home", type=finite_float, nargs="+", default=None,
                   help="track: home posture, one value per joint (default 0)")


def _torque_limit(text: str):
    """--torque-limit: one number for every active joint, or 'effort' (the robot file's)."""
    if text == "effort":
        return text
    return bounded_float(0.0, 1e6, "N·m")(text)


def _realism_arguments(p) -> None:
    """The realism flags of ``simulate`` (:func:`ftsm_fast.sim.realism.realism`; all off by
    default)."""
    from ftsm_fast.sim.realism import MAX_DELAY, VELOCITY

    g = p.add_argument_group("realism (sensors and actuators; all off by default)")
    g.add_argument("--torque-limit", type=_torque_limit, nargs="+", default=None,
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


def _realism_options(args) -> dict:
    """The realism options given on the command line (``--torque-limit``: one value or 'effort'
    as itself, several as a list)."""
    options = {k: getattr(args, k) for k in REALISM_FLAGS if getattr(args, k) is not None}
    limit = options.get("torque_limit")
    if limit is not None:
        if "effort" in limit and len(limit) > 1:
            raise ValueError("--torque-limit: 'effort' stands alone (the robot file's limits)")
        options["torque_limit"] = limit[0] if len(limit) == 1 else limit
    return options


def _replay(args):
    """The run ``args.replay`` = (DIR, RUN_ID) of a campaign, exactly as the campaign ran it."""
    from ftsm_fast.campaign import replay_settings
    from ftsm_fast.sim.experiments import run_scenario

    folder, run_id = args.replay
    c, controller, level, params, real = replay_settings(folder, run_id)
    run = run_scenario(c.scenario, controller=controller, plant=c.plant, rate=c.rate,
                       substeps=c.substeps, duration=c.duration, model=c.model,
                       track_options=c.track or None, realism=real, plant_params=params,
                       gains=c.gains.get(controller))
    run.settings.update(replay=run_id, plant_params=dict(zip(run.model.param_names,
                                                            params.tolist(), strict=True)))
    return c, run


def _gain_options(args) -> tuple[str | None, dict | None]:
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


def _gain_arguments(p: argparse.ArgumentParser) -> None:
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
        from ftsm_fast.campaign import trajectory_row

        c, run = _replay(args)
        row = trajectory_row(c, run)
    else:
        track = _track_options(args)
        duration = args.duration
        if duration is None and args.scenario == "track":
            duration = TRACK["duration"]
        controller, gains = _gain_options(args)
        if args.gains is not None:
            duration = _tuned_settings(args, duration)
        try:
            run = run_scenario(args.scenario, controller=controller,
                               switching=args.switching, plant=args.plant, rate=args.rate,
                               substeps=args.substeps, duration=duration, width=args.width,
                               delta_dot_mode=args.delta_dot,
                               plant_scale=dict(args.plant_scale), model=args.model,
                               track_options=track, realism=_realism_options(args),
                               gains=gains, reference=args.reference, q0=args.q0,
                               qd0=args.qd0)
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


def _campaign(args) -> int:
    from ftsm_fast.campaign import load_campaign, run_campaign

    start = time.perf_counter()
    c = load_campaign(args.spec)
    summary = run_campaign(c, args.out, workers=args.workers, scheduler=args.scheduler,
                           batch_size=args.batch_size)
    for g in summary["groups"]:
        level = "" if g["level"] is None else f" {c.sweep_field} = {g['level']:g}:"
        lo, hi = g["wilson95"]
        print(f"{g['controller']}:{level} success {g['successes']}/{g['runs']}"
              f" ({100 * g['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}–{100 * hi:.1f} %),"
              f" median RMS {g['metrics']['rms_error']['p50'] or float('nan'):.3g} rad")
    t = summary["timing"]
    memory = (f"; peak memory of a worker {t['worker_max_rss_mib']:.0f} MiB"
              if "worker_max_rss_mib" in t else "")
    print(f"wrote {args.out}/runs.parquet, summary.json, summary.md and"
          f" {', '.join(summary['figures'])} in {time.perf_counter() - start:.1f} s"
          f" ({t['runs_executed']} runs executed{memory})")
    return 0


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
                  track_options=_track_options(args))
    run, ours = cmp.pop("run"), cmp.pop("ours")
    print(json.dumps(cmp, indent=1, ensure_ascii=False))
    if args.plot:
        from ftsm_fast.sim.plots import mujoco_figure

        print("figure:", args.out / mujoco_figure(dict(cmp, run=run), ours, args.out))
    return 0


def _deploy(args) -> int:
    from ftsm_fast.deploy.franka import deploy
    from ftsm_fast.deploy.franka_sim import SimulatorError
    from ftsm_fast.deploy.limits import DeployError

    controller, gains = _gain_options(args)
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


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (argument types validate values before any work)."""
    parser = parser_for("python -m ftsm_fast", "ftsm-fast", __doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("reproduce", help="run Section IV's scenarios and studies")
    p.add_argument("--out", default="out", type=output_folder,
                   help="folder for figures and summary.json (default out)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help=f"seconds per run (default {DEFAULTS['duration']:g})")
    p.set_defaults(func=_reproduce)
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
    _track_arguments(p)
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
    _gain_arguments(p)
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
    _realism_arguments(p)
    p.add_argument("--save", default=None, type=output_file, metavar="FILE",
                   help="write every recorded signal with its unit: FILE.npz, FILE.csv or"
                        " FILE.parquet (the run's settings in its metadata)")
    p.add_argument("--save-every", type=bounded_int(1, 10**9), default=1, metavar="N",
                   help="with --save: keep every N-th sample (default 1: all; A1's 10 s at"
                        " 10 kHz is 1e5 rows, about 70 MB as CSV)")
    p.add_argument("--plot", action="store_true", help="write the figures")
    p.add_argument("--out", default=None, help="folder for --plot (default out/simulate; a"
                   " replay's: out/replay/CONTROLLER-LEVEL-RUN)")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("campaign", help="run a Monte-Carlo robustness campaign on Dask")
    p.add_argument("spec", type=nonempty, help="the campaign spec (TOML; docs/campaigns.md)")
    p.add_argument("--out", required=True, type=output_folder,
                   help="folder of the results; rerunning into it resumes")
    p.add_argument("--workers", type=bounded_int(1, 1024), default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT (instead of a local cluster)")
    p.add_argument("--batch-size", type=bounded_int(1, 10**6), default=None,
                   help="runs per task (default: about 2 s of work, from a measured run)")
    p.set_defaults(func=_campaign)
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
    p.set_defaults(func=_tune)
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
    p = sub.add_parser("mujoco", help="run a scenario in MuJoCo with our step as controller")
    p.add_argument("scenario", choices=[*SCENARIOS, "track"],
                   help="A1, A2 (brake locked in MuJoCo) or B (no brake) of arm3, or track of any"
                        " model")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    _track_arguments(p)
    p.add_argument("--controller", default=None,
                   help="step kernel (default: step_locked for A, step_free for B)")
    p.add_argument("--duration", type=DURATION, default=4.0, help="seconds (default 4)")
    p.add_argument("--plot", action="store_true", help="write a PNG of the tracking")
    p.add_argument("--out", default=None, help="folder for --plot (default out/mujoco)")
    p.set_defaults(func=_mujoco)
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
    _gain_arguments(p)
    p.add_argument("--baselines", action="store_true",
                   help="also run the PD (our Coriolis compensation) and libfranka's joint"
                        " impedance on the same reference, after the controller")
    p.add_argument("--model", default=None, type=nonempty,
                   help="a built-in model or a model folder (default fr3)")
    p.add_argument("--connect-timeout", type=bounded_float(0.0, 600.0, "s"), default=60.0,
                   help="seconds to wait for the robot to answer (default 60)")
    p.add_argument("--out", default="out/deploy", type=output_folder,
                   help="folder of report.json, report.md and the figures (default out/deploy)")
    p.set_defaults(func=_deploy)
    p = sub.add_parser("list", help="list the scenarios and the controllers with their gains")
    p.add_argument("--model", default="arm3", type=nonempty,
                   help="a built-in model or a model folder (default arm3)")
    p.set_defaults(func=_list)
    embed_commands(sub)
    identify_commands(sub)
    parser.subcommands = sub.choices  # for errors raised after parsing, in argparse's form
    return parser


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and check the arguments (the plot folder too, before any run)."""
    parser = build_parser()
    refuse_unknown_options(parser, parser.subcommands,
                           sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(argv)
    sub = parser.subcommands[args.command]
    if args.command in ("simulate", "mujoco"):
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
    if args.command == "simulate" and args.save is not None:
        from ftsm_fast.sim.records import FORMATS

        if args.save.suffix not in FORMATS:
            sub.error(f"argument --save: {args.save}: the format is chosen by the suffix, one"
                      f" of {', '.join(FORMATS)}")
    if args.command in ("simulate", "mujoco"):
        track_only = [f"--{k}" for k in ("amp", "omega", "home") if getattr(args, k) is not None]
        if track_only and args.scenario != "track":
            sub.error(f"argument {track_only[0]}: only used with scenario 'track'")
    if args.command in ("campaign", "tune") and args.workers and args.scheduler:
        sub.error("argument --workers: the workers of --scheduler are started by hand")
    if args.command == "simulate":
        if args.replay is not None:
            given = [f"--{k.replace('_', '-')}" for k, v in vars(args).items()
                     if k not in ("command", "func", "replay", "plot", "out", "switching",
                                  "model", "plant_scale", "save", "save_every", "gain",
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
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    try:
        return args.func(args)
    except (ValueError, SpecError, GainError, SimulationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        hint = {"campaign": f"; the finished batches are in {args.out}/batches: rerun the same"
                            " command to resume",
                "deploy": f"; the report of what ran is in {args.out}",
                "tune": f"; every finished trial is in {args.out}/study.db: rerun with --resume"
                        " to go on"}.get(args.command, "")
        if args.command == "deploy" and not (args.out / "report.json").is_file():
            hint = ""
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
