"""The controller object's cost: ``Model.controller``'s call against the loop body a ``py_call``
user writes for the same sample (measurements and reference written into the views, ``run()``,
the state fed back), side by side in interleaved rounds on arm3's law 44, and ``run()`` alone.
Target (product issue): the call ≤ 1.2× the py_call loop body.

``python -m benchmarks.controller [--samples N] [--rounds K] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ftsm_fast import load_model
from ftsm_fast.cli import output_file
from ftsm_fast.cli import run as run_cli


def _inputs(n_samples: int, dt: float):
    t = np.arange(n_samples) * dt
    w = 2 * np.pi
    ref = np.stack([np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t)], axis=1)
    q = np.column_stack([0.5 + 0.1 * np.sin(t), 0.2 * np.cos(t), np.zeros_like(t)])
    qd = np.column_stack([0.1 * np.cos(t), -0.2 * np.sin(t), np.zeros_like(t)])
    refs = np.repeat(ref[:, :, None], 2, axis=2)  # (N, 3, R): both tracked joints alike
    return t, q, qd, refs


def controller_section(samples: int = 20_000, rounds: int = 7, progress=print) -> dict:
    """Median ns per sample of each way, over ``rounds`` interleaved rounds of ``samples``."""
    arm, dt = load_model("arm3"), 1e-4
    t, q, qd, refs = _inputs(samples, dt)
    ctrl = arm.controller("step", dt=dt)
    step = arm.py_call("step")
    step.dt[0] = dt
    clock = time.perf_counter_ns

    def by_controller() -> int:
        ctrl.reset(q[0], qd[0])
        t0 = clock()
        for k in range(samples):
            r = refs[k]
            ctrl(q[k], qd[k], t[k], r[0], r[1], r[2])
        return clock() - t0

    def by_py_call() -> int:
        step.state[:] = [1.0, 1.0, 0.0, 0.0]
        step.e0[:] = q[0, :2]
        t0 = clock()
        for k in range(samples):
            r = refs[k]
            step.t[0] = t[k]
            step.q[:] = q[k]
            step.qd[:] = qd[k]
            step.q_ref[:], step.qd_ref[:], step.qdd_ref[:] = r[0], r[1], r[2]
            step.run()
            step.state[:] = step.state_next
        return clock() - t0

    def run_only() -> int:
        run = step.run
        t0 = clock()
        for _ in range(samples):
            run()
        return clock() - t0

    ways = {"controller": by_controller, "py_call_loop_body": by_py_call, "run_only": run_only}
    for way in ways.values():
        way()  # compile, warm caches
    times: dict[str, list[float]] = {name: [] for name in ways}
    for i in range(rounds):
        for name, way in ways.items():
            times[name].append(way() / samples)
        progress(f"controller: round {i + 1}/{rounds}")
    median = {name: float(np.median(v)) for name, v in times.items()}
    ratio = median["controller"] / median["py_call_loop_body"]
    return {"ns_per_sample": median, "controller_over_py_call_loop_body": ratio,
            "target": 1.2, "target_met": ratio <= 1.2, "samples": samples, "rounds": rounds}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.controller",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=20_000, help="samples per round")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    parser.add_argument("--json", default=None, type=output_file, help="write the result")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    res = controller_section(args.samples, args.rounds,
                             progress=lambda m: print(m, file=sys.stderr, flush=True))
    ns = res["ns_per_sample"]
    print(f"controller call {ns['controller']:.0f} ns, py_call loop body"
          f" {ns['py_call_loop_body']:.0f} ns (run() alone {ns['run_only']:.0f} ns):"
          f" {res['controller_over_py_call_loop_body']:.2f}× (target ≤ 1.2×:"
          f" {'met' if res['target_met'] else 'missed'})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    run_cli(main)
