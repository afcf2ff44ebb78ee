"""The Franka loop's own work per cycle, without a robot: ``deploy franka``'s code between
``readOnce``'s return and the call of ``writeOnce`` (its ``ours_ns``) for law 44 on the FR3 —
the robot state into arrays, the fused compiled cycle (:mod:`ftsm_fast.deploy.cycle`: the
ramped reference, the state guard, the generated step, our g(q), the command guard) and the
command object — each part timed on its own, beside the same work composed in Python as the
loop did before the cycle was fused (five calls: the reference, the state guard, the controller
object's py_call C step, g(q) and the command guard). Called back to back, and with the process
sleeping between cycles as a 1 kHz loop does (``readOnce`` blocks for the rest of the
millisecond); the cases are interleaved in rounds, so load moves them alike. Targets (issue 39):
ours ≤ 10 µs median and ≤ 30 µs p99.9 in the loop.

``python -m benchmarks.deploy [--calls N] [--out DIR]`` writes ``DIR/benchmark.json`` and
``DIR/benchmark.md`` (default ``docs/deploy``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ftsm_fast.cli import bounded_int, output_folder
from ftsm_fast.cli import run as run_cli

REPO = Path(__file__).resolve().parent.parent
HOME = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])  # franka-sim's start posture
#: The sleep between calls in the "as in the loop" case (s): a 1 kHz cycle less its work.
PAUSE = 0.0009
#: Interleaved rounds of every (path, case).
ROUNDS = 5
#: The parts of the fused path, in the loop's order.
PARTS = ("state_in", "cycle", "command_out")
#: The targets of the fused path's total (ns).
TARGETS = {"median": 10_000.0, "p99_9": 30_000.0}


class _State:
    """What ``readOnce`` returns that the loop reads: pylibfranka's ``RobotState`` holds q and
    dq as Python lists of floats and its time as an object with ``to_sec()``."""

    class _Time:
        def __init__(self, s: float) -> None:
            self.s = s

        def to_sec(self) -> float:
            return self.s

    def __init__(self) -> None:
        self.q, self.dq, self.time = HOME.tolist(), [0.0] * 7, self._Time(0.0)


def _percentiles(ns: np.ndarray) -> dict:
    return {"median": float(np.median(ns)), "p99": float(np.percentile(ns, 99)),
            "p99_9": float(np.percentile(ns, 99.9)), "max": float(ns.max())}


def cycle_section(calls: int = 5000) -> dict:
    """Percentiles (ns) of a cycle's own work: the fused path's parts and total, and the
    composed path's total, back to back and with :data:`PAUSE` between cycles."""
    import pylibfranka as pf

    import ftsm_fast
    from ftsm_fast.deploy.guard import Guard
    from ftsm_fast.deploy.limits import RATE
    from ftsm_fast.deploy.reference import Reference
    from ftsm_fast.deploy.torque import LawCommand

    model = ftsm_fast.load_model("fr3")
    duration = calls / RATE + 2.0
    law = LawCommand(model, "step", None)
    guard = Guard(model.manifest["joints"])
    law.bind(Reference(HOME.copy(), np.ones(7), duration=duration), guard)
    # the composed path: the controller object (py_call C step), g(q), the guard, in Python
    controller = model.controller("step", dt=1.0 / RATE, delta0=0.0)
    gravity, params = model.kernel("gravity"), model.params
    composed_guard = Guard(model.manifest["joints"])
    traj = Reference(HOME.copy(), np.ones(7), duration=duration)
    ref = (np.empty(7), np.empty(7), np.empty(7))
    g, tau = np.zeros(7), np.zeros(7)
    state = _State()
    q, qd = np.empty(7), np.empty(7)

    def fused(k: int, lap) -> None:
        t = k / RATE
        start = time.perf_counter_ns()
        t = state.time.to_sec() + t
        q[:] = state.q
        qd[:] = state.dq
        mid = time.perf_counter_ns()
        law.cycle(t, min(t, duration), q, qd)
        end = time.perf_counter_ns()
        cmd = pf.Torques(law.tau.tolist())
        cmd.motion_finished = False
        done = time.perf_counter_ns()
        lap((mid - start, end - mid, done - end))

    def composed(k: int, lap) -> None:
        t = k / RATE
        start = time.perf_counter_ns()
        t = state.time.to_sec() + t
        q[:] = state.q
        qd[:] = state.dq
        traj.at(t, *ref)
        composed_guard.state_fault(q, qd)
        u = controller(q, qd, t, *ref)
        gravity(q, params, g)
        np.subtract(u, g, out=tau)
        composed_guard.command(tau, g)
        cmd = pf.Torques(tau.tolist())
        cmd.motion_finished = False
        lap((time.perf_counter_ns() - start,))

    paths = {"fused": fused, "composed": composed}
    cases = {"back_to_back": 0.0, "as_in_the_loop": PAUSE}
    per_round = max(calls // ROUNDS, 1)
    laps = {(p, c): [] for p in paths for c in cases}
    for _ in range(ROUNDS):
        for (path, case), kept in laps.items():
            law.reset(HOME, np.zeros(7))
            controller.reset(HOME, np.zeros(7), 0.0, HOME)
            guard.last[:] = composed_guard.last[:] = 0.0
            pause = cases[case]
            for k in range(per_round):
                if pause:
                    time.sleep(pause)
                paths[path](k, kept.append)
    out = {"calls": per_round * ROUNDS, "rounds": ROUNDS, "targets_ns": TARGETS}
    for case in cases:
        fused_parts = np.array(laps[("fused", case)], dtype=float)
        out[case] = {"fused": _percentiles(fused_parts.sum(axis=1)),
                     "parts": {name: _percentiles(fused_parts[:, i])
                               for i, name in enumerate(PARTS)},
                     "composed": _percentiles(np.array(laps[("composed", case)], float)[:, 0])}
        out[case]["composed_over_fused_median"] = (out[case]["composed"]["median"]
                                                   / out[case]["fused"]["median"])
    loop = out["as_in_the_loop"]["fused"]
    out["targets_met"] = {k: loop[k] <= v for k, v in TARGETS.items()}
    return out


def markdown(r: dict) -> str:
    """``benchmark.md`` of :func:`cycle_section`'s numbers."""
    rows = ["| law 44 on the FR3, one cycle's own work | median [µs] | p99 [µs] | p99.9 [µs] |"
            " max [µs] |", "|---|---|---|---|---|"]

    def row(label: str, c: dict) -> str:
        return (f"| {label} | {c['median'] / 1e3:.1f} | {c['p99'] / 1e3:.1f} |"
                f" {c['p99_9'] / 1e3:.1f} | {c['max'] / 1e3:.1f} |")

    for case, label in (("back_to_back", "back to back"),
                        ("as_in_the_loop", f"{PAUSE * 1e3:g} ms of sleep between cycles")):
        c = r[case]
        rows.append(row(f"**{label}: fused, total**", c["fused"]))
        rows += [row(f"{label}: {name.replace('_', ' ')}", c["parts"][name]) for name in PARTS]
        rows.append(row(f"{label}: composed in Python (before)", c["composed"]))
    loop = r["as_in_the_loop"]
    verdict = ", ".join(f"{k.replace('_', '.')} ≤ {v / 1e3:g} µs"
                        f" {'met' if r['targets_met'][k] else 'missed'}"
                        for k, v in r["targets_ns"].items())
    return "\n".join(rows) + (
        f"\n\n{r['calls']} cycles per case in {r['rounds']} interleaved rounds; a part's"
        " percentiles are its own (they do not add up to the total's). In the loop the composed"
        f" path's median is {loop['composed_over_fused_median']:.1f}× the fused one's."
        f" Targets in the loop: {verdict}.\n")


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.deploy",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=bounded_int(100, 10**6), default=5000,
                        help="cycles timed per case (default 5000)")
    parser.add_argument("--out", type=output_folder, default=REPO / "docs/deploy",
                        help="folder of benchmark.json and benchmark.md (default docs/deploy)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ftsm_fast.core.outputs import publish

    print(publish(args.out, "benchmark", cycle_section(args.calls), markdown))
    return 0


if __name__ == "__main__":
    run_cli(lambda: main(sys.argv[1:]))
