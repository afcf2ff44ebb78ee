"""The tune section: trials per second of ``python -m ftsm_fast tune`` on 1 worker and on every
core, and a trial's overhead over its campaign runs (the workers' own seconds in the compiled
runs, measured in the same tune: overhead = slots × the trials' wall time ÷ those seconds − 1);
the whole command's wall time (cluster start, the trials, the validation campaigns, the figures)
beside the plain compiled loop on the same plants. Targets (issue 23): overhead ≤ 10 %; 100
trials of 100 runs of 5 s at 1 kHz on arm3 in ≤ 3 minutes here.

``python -m benchmarks.tune [--trials N] [--out DIR]`` writes ``DIR/benchmark.json`` and
``DIR/benchmark.md`` (default ``docs/tuning``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from ftsm_fast.cli import bounded_int, output_folder
from ftsm_fast.cli import run as run_cli

REPO = Path(__file__).resolve().parent.parent
#: The spec timed: law 44 on A2 of arm3, masses within ±30 %, 100 runs of 5 s at 1 kHz.
SPEC = REPO / "examples" / "tuning" / "a2_success.toml"


def tune_section(trials: int = 100, cores: int | None = None, progress=print) -> dict:
    """Time the tune of :data:`SPEC` with ``trials`` trials on local clusters of 1 and of
    ``cores`` workers (default: one per core), and the plain loop on the same plants."""
    from ftsm_fast.campaign.batch import simulate_batch_of
    from ftsm_fast.tuning import load_tuning, run_tune

    t = load_tuning(SPEC)
    c = t.campaign
    simulate_batch_of(c, 0, t.controller, range(2))  # compile
    t0 = time.perf_counter()
    simulate_batch_of(c, 0, t.controller, range(c.runs))
    plain = (time.perf_counter() - t0) / c.runs
    cores = cores or os.cpu_count() or 1
    out = {"spec": str(SPEC.relative_to(REPO)), "trials": trials, "runs_per_trial": c.runs,
           "duration_s": c.duration, "rate_hz": c.rate, "cores": cores,
           "plain_loop_s_per_run": plain}
    for workers in sorted({1, cores}):
        progress(f"tune: {trials} trials of {c.runs} runs on {workers} worker(s)")
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = run_tune(t, Path(tmp) / "out", trials=trials, workers=workers,
                               progress=False)
            wall = time.perf_counter() - t0
        tm = summary["timing"]
        out[f"workers_{workers}"] = {
            "command_s": wall, "trials_s": tm["tune_s"], "compute_s": tm["compute_s"],
            "trials_per_s": tm["trials_told"] / tm["tune_s"], "overhead": tm["overhead"],
            "runs_per_s": tm["trials_told"] * c.runs / tm["tune_s"], "block": tm["block"],
            "compute_s_per_run": tm["compute_s"] / (tm["trials_told"] * c.runs)}
    return out


def markdown(res: dict) -> str:
    """The section as Markdown (docs/tuning.md includes it)."""
    lines = [f"`{res['spec']}`: {res['trials']} trials of {res['runs_per_trial']} runs of"
             f" {res['duration_s']:g} s at {res['rate_hz'] / 1000:g} kHz; the plain compiled"
             f" loop: {1000 * res['plain_loop_s_per_run']:.2f} ms per run on the client.", "",
             "| workers | trials/s | runs/s | overhead over the trials' runs | ms per run in a"
             " worker | trials s | whole command s |", "|---|---|---|---|---|---|---|"]
    for key in sorted(k for k in res if k.startswith("workers_")):
        w = res[key]
        lines.append(f"| {key.split('_')[1]} | {w['trials_per_s']:.2f} | {w['runs_per_s']:.0f} |"
                     f" {100 * w['overhead']:+.1f} % | {1000 * w['compute_s_per_run']:.2f} |"
                     f" {w['trials_s']:.1f} | {w['command_s']:.1f} |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.tune",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=bounded_int(2, 10_000), default=100,
                        help="trials per tune (default 100)")
    parser.add_argument("--out", type=output_folder, default=REPO / "docs/tuning",
                        help="folder of benchmark.json and benchmark.md (default docs/tuning)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ftsm_fast.core.outputs import publish

    print(publish(args.out, "benchmark",
                  tune_section(args.trials, progress=lambda m: print(m, file=sys.stderr)),
                  markdown))
    return 0


if __name__ == "__main__":
    run_cli(lambda: main(sys.argv[1:]))
