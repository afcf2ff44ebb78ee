"""``python -m benchmarks [--quick] [--json PATH] [--md PATH]``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# OpenBLAS's worker threads spin for a while after any BLAS call; on a 2-core machine they take
# a core from the timed loops (the C step's median moved between 175 and 240 ns from run to run)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from benchmarks.harness import IncorrectVariant, markdown, run  # noqa: E402
from ftsm_fast.cli import output_file, output_folder  # noqa: E402
from ftsm_fast.cli import run as run_cli  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (output files checked before the run)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("--quick", action="store_true",
                        help="small counts, m ≤ 3, the built-in robots as built (no fresh"
                             " builds, no first-use section: python -m benchmarks.first_use),"
                             " one Dask cluster (< ~60 s once the caches are warm)")
    parser.add_argument("--json", default=None, type=output_file,
                        help="write the results as JSON (folder checked before the run)")
    parser.add_argument("--md", default=None, type=output_file,
                        help="write the markdown tables")
    parser.add_argument("--figures", default=None, type=output_folder,
                        help="write latency.png and scaling.png into this folder (default: the"
                             " folder of --json, if given)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    latencies: dict = {}
    try:
        res = run(args.quick, progress=lambda msg: print(msg, file=sys.stderr, flush=True),
                  latencies=latencies)
    except IncorrectVariant as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    table = markdown(res)
    print(table)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    if args.md:
        with open(args.md, "w") as fh:
            fh.write(table + "\n")
    folder = args.figures or (Path(args.json).parent if args.json else None)
    if folder is not None:
        from benchmarks.figures import latency_figure, scaling_figure

        for path in (latency_figure(latencies, Path(folder) / "latency.png"),
                     scaling_figure(res, Path(folder) / "scaling.png")):
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    run_cli(main)
