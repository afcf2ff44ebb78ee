"""Command line: ``python -m ftsm_fast {reproduce, simulate, list}``."""

from __future__ import annotations

import argparse
import json
import sys
import time

from ftsm_fast.scenarios import DEFAULTS, SCENARIOS, SWITCHING
from ftsm_fast.sim import SimulationError
from ftsm_fast.spec import SpecError


def _reproduce(args) -> int:
    from ftsm_fast.experiments import reproduce, summary_table

    start = time.perf_counter()
    summary = reproduce(args.out, progress=lambda msg: print(msg, flush=True),
                        duration=args.duration)
    print(summary_table(summary))
    for name, r in summary["scenarios"].items():
        for note in r["notes"]:
            print(f"{name}: {note}")
    print(f"wrote {args.out}/summary.json and figures in {time.perf_counter() - start:.1f} s")
    return 0


def _simulate(args) -> int:
    from ftsm_fast.experiments import measure, run_scenario

    scale = {}
    for item in args.plant_scale or []:
        key, _, value = item.partition("=")
        try:
            scale[key] = float(value)
        except ValueError:
            raise SystemExit(f"error: --plant-scale expects NAME=FACTOR, got {item!r}") from None
    run = run_scenario(args.scenario, controller=args.controller, switching=args.switching,
                       plant=args.plant, rate=args.rate, substeps=args.substeps,
                       duration=args.duration, width=args.width,
                       delta_dot_mode=args.delta_dot, plant_scale=scale)
    result = dict(measure(run), settings=run.settings)
    print(json.dumps(result, indent=1, default=float))
    if args.plot:
        from pathlib import Path

        from ftsm_fast.plots import scenario_figures

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        print("figures:", ", ".join(scenario_figures(run, out)), "in", out)
    return 0


def _mujoco(args) -> int:
    from pathlib import Path

    from ftsm_fast.mujoco_sim import compare

    cmp = compare(args.scenario, args.duration, controller=args.controller)
    run, ours = cmp.pop("run"), cmp.pop("ours")
    print(json.dumps(cmp, indent=1))
    if args.plot:
        from ftsm_fast.plots import mujoco_figure

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        print("figure:", out / mujoco_figure(dict(cmp, run=run), ours, out))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ftsm_fast", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("reproduce", help="run Section IV's scenarios and studies")
    p.add_argument("--out", default="out", help="folder for figures and summary.json")
    p.add_argument("--duration", type=float, default=None,
                   help=f"seconds per run (default {DEFAULTS['duration']:g})")
    p.set_defaults(func=_reproduce)
    p = sub.add_parser("simulate", help="run one scenario")
    p.add_argument("scenario", help=f"one of {', '.join(SCENARIOS)}")
    p.add_argument("--controller", default=None, help="step kernel (default: the scenario's)")
    p.add_argument("--switching", default="sign", choices=list(SWITCHING))
    p.add_argument("--plant", default=None, choices=["paper", "locked", "free"])
    p.add_argument("--rate", type=float, default=None,
                   help=f"controller rate, Hz (default {DEFAULTS['rate']:g})")
    p.add_argument("--substeps", type=int, default=None,
                   help=f"RK4 steps per sample (default {DEFAULTS['substeps']})")
    p.add_argument("--duration", type=float, default=None,
                   help=f"seconds (default {DEFAULTS['duration']:g})")
    p.add_argument("--width", type=float, default=None,
                   help="sat/tanh boundary-layer width (default: the registry's, see 'list')")
    p.add_argument("--delta-dot", type=float, default=None, choices=[0.0, 1.0],
                   help="δ̇ estimate: 0 → δ̇ := 0 (default), 1 → backward difference")
    p.add_argument("--plant-scale", nargs="*", metavar="NAME=FACTOR",
                   help="scale plant parameters, e.g. m_l2=1.2 (controller keeps nominal)")
    p.add_argument("--plot", action="store_true", help="write the figures")
    p.add_argument("--out", default="out", help="folder for --plot")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("mujoco", help="run a scenario in MuJoCo with our step as controller")
    p.add_argument("scenario", help="A1, A2 (brake locked in MuJoCo) or B (no brake)")
    p.add_argument("--controller", default=None,
                   help="step kernel (default: step_locked for A, step_free for B)")
    p.add_argument("--duration", type=float, default=4.0, help="seconds (default 4)")
    p.add_argument("--plot", action="store_true", help="write a PNG of the tracking")
    p.add_argument("--out", default="out", help="folder for --plot")
    p.set_defaults(func=_mujoco)
    p = sub.add_parser("list", help="list the scenarios")
    p.set_defaults(func=lambda a: print("\n".join(f"{k}: {v.title} ({v.figures})"
                                                  for k, v in SCENARIOS.items())) or 0)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (KeyError, ValueError, SpecError, SimulationError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) else str(exc)
        print(f"error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stderr.close()
        sys.exit(0)
