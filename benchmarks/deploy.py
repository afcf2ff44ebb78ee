"""The Franka loop's own work per cycle, without a robot: the ramped reference, the state guard,
law 44 on the FR3 (the py_call C step through the controller object, our g(q)) and the command
guard — called back to back, and with the process sleeping between calls as a 1 kHz loop does
(``readOnce`` blocks for the rest of the millisecond). Side by side in one run, so the ratio is
the cost of waking up cold on this machine. Target (issue 22): p99.9 ≤ 50 µs in the loop.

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


def cycle_section(calls: int = 5000) -> dict:
    """Percentiles (ns) of one cycle's work, back to back and with :data:`PAUSE` between calls."""
    import ftsm_fast
    from ftsm_fast.deploy.guard import Guard
    from ftsm_fast.deploy.limits import RATE
    from ftsm_fast.deploy.reference import Reference
    from ftsm_fast.deploy.torque import LawCommand

    model = ftsm_fast.load_model("fr3")
    law = LawCommand(model, "step", None)
    guard = Guard(model.manifest["joints"])
    traj = Reference(HOME.copy(), np.ones(7), duration=calls / RATE + 2.0)
    q, qd, tau = HOME.copy(), np.zeros(7), np.zeros(7)
    ref = (np.empty(7), np.empty(7), np.empty(7))
    traj.at(0.0, *ref)
    law(0.0, q, qd, ref, tau)
    guard.command(tau, law.g)
    out = {}
    for case, pause in (("back_to_back", 0.0), ("as_in_the_loop", PAUSE)):
        law.reset(q, qd)
        guard.last[:] = 0.0
        ns = np.empty(calls, dtype=np.int64)
        for k in range(calls):
            if pause:
                time.sleep(pause)
            start = time.perf_counter_ns()
            t = k / RATE
            traj.at(t, *ref)
            guard.state_fault(q, qd)
            law(t, q, qd, ref, tau)
            guard.command(tau, law.g)
            ns[k] = time.perf_counter_ns() - start
        out[case] = {"median": float(np.median(ns)), "p99": float(np.percentile(ns, 99)),
                     "p99_9": float(np.percentile(ns, 99.9)), "max": float(ns.max())}
    out["ratio_median"] = out["as_in_the_loop"]["median"] / out["back_to_back"]["median"]
    out["calls"] = calls
    out["target_p99_9_ns"] = 50_000.0
    return out


def markdown(r: dict) -> str:
    """``benchmark.md`` of :func:`cycle_section`'s numbers."""
    rows = ["| law 44 on the FR3, one cycle's own work | median [µs] | p99 [µs] | p99.9 [µs] |"
            " max [µs] |", "|---|---|---|---|---|"]
    for case, label in (("back_to_back", "called back to back"),
                        ("as_in_the_loop", f"{PAUSE * 1e3:g} ms of sleep between calls")):
        c = r[case]
        rows.append(f"| {label} | {c['median'] / 1e3:.1f} | {c['p99'] / 1e3:.1f} |"
                    f" {c['p99_9'] / 1e3:.1f} | {c['max'] / 1e3:.1f} |")
    return "\n".join(rows) + (f"\n\n{r['calls']} calls each; sleeping between calls makes the"
                              f" median {r['ratio_median']:.1f} times slower.\n")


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
