"""The identification's cost: the whole pipeline on the DFKI double pendulum's six logs (filter,
stack, fit, build), the same with its leave-one-log-out cross-validation (``--cv``: every choice
of the default grid, six folds), and the base-parameter extraction for the Panda beside the
field's usual route (Pinocchio's ``computeJointTorqueRegressor`` stacked at the same number of
states, then a pivoted QR), side by side in one run. Targets: the identification ≤ 20 s and
with the cross-validation ≤ 2 min (issue 38), the Panda's base parameters ≤ 0.5 s (issue 21).
The accuracy targets of issue 38 are the comparison's
(``examples/identification/double_pendulum/compare.py``: docs/identification/comparison.md).

``python -m benchmarks.identification [--rounds K] [--out DIR]`` writes
``DIR/benchmark.json`` and ``DIR/benchmark.md`` (default ``docs/identification``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ftsm_fast.cli import bounded_int, output_folder
from ftsm_fast.cli import run as run_cli

REPO = Path(__file__).resolve().parent.parent
SPEC = REPO / "examples/identification/double_pendulum/identify.toml"
PANDA = REPO / "src/ftsm_fast/robots/panda.urdf"


def _median(fn, rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def identification_section(rounds: int = 3) -> dict:
    """Median seconds of each measured job."""
    from codegen.emit.cse import optimize
    from codegen.regressor import (
        STATES_PER_JOINT,
        base_parameters,
        derive_regressor,
        regressor_kernel,
    )
    from ftsm_fast.core.standard import random_states
    from ftsm_fast.describe.descriptions import load_spec
    from ftsm_fast.identify.pipeline import identify

    with tempfile.TemporaryDirectory() as tmp:
        stages = []

        def run_identify():
            stages.append(identify(SPEC, Path(tmp) / "out")["timings_s"])
        pendulum = _median(run_identify, rounds)
        start = time.perf_counter()
        cv_stages = identify(SPEC, Path(tmp) / "cv", cv=True)["timings_s"]
        cross_validated = time.perf_counter() - start
    spec = load_spec("panda")
    reg = derive_regressor(spec)
    program = optimize(regressor_kernel(reg))
    ours = _median(lambda: base_parameters(reg, spec.param_values, program=program), 5)

    import pinocchio as pin

    pm = pin.buildModelFromUrdf(str(PANDA))
    locked = [pm.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    pm = pin.buildReducedModel(pm, locked, pin.neutral(pm))
    data = pm.createData()
    s = random_states(pm.nq, STATES_PER_JOINT * pm.nq)

    def pinocchio_route():
        import scipy.linalg

        W = np.vstack([pin.computeJointTorqueRegressor(pm, data, s["q"][k], s["qd"][k],
                                                       s["qdd"][k]) for k in range(len(s["q"]))])
        _, R, _ = scipy.linalg.qr(W, mode="economic", pivoting=True)
        return int(np.sum(np.abs(np.diag(R)) > 1e-8 * abs(R[0, 0])))
    peer = _median(pinocchio_route, 5)
    return {"pendulum_identification_s": pendulum,
            "pendulum_cross_validated_s": cross_validated,
            "pendulum_cross_validation_s": cv_stages["cross-validation"],
            "pendulum_stages_s": {k: statistics.median(st[k] for st in stages)
                                  for k in stages[0]},
            "panda_base_parameters_s": ours, "panda_pinocchio_stack_and_qr_s": peer,
            "targets_s": {"pendulum_identification": 20.0, "pendulum_cross_validated": 120.0,
                          "panda_base_parameters": 0.5}}


def markdown(r: dict) -> str:
    """``benchmark.md`` of :func:`identification_section`'s numbers."""
    t = r["targets_s"]
    rows = ["| job | median (s) | target (s) |", "|---|---|---|",
            f"| the pendulum's identification, six logs (filter, stack, fit, build) |"
            f" {r['pendulum_identification_s']:.2f} | ≤ {t['pendulum_identification']:g} |",
            f"| the same with its cross-validation (`--cv`, once; the cross-validation"
            f" {r['pendulum_cross_validation_s']:.1f} s of it) |"
            f" {r['pendulum_cross_validated_s']:.1f} | ≤ {t['pendulum_cross_validated']:g} |",
            f"| the Panda's base parameters (91 standard, the optimised regressor given) |"
            f" {r['panda_base_parameters_s']:.3f} | ≤ {t['panda_base_parameters']:g} |",
            f"| the same rank by Pinocchio's regressor stacked and a pivoted QR |"
            f" {r['panda_pinocchio_stack_and_qr_s']:.3f} | — |"]
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in r["pendulum_stages_s"].items())
    return "\n".join(rows) + f"\n\nThe identification's stages: {stages}.\n"


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.identification",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=bounded_int(1, 100), default=3,
                        help="identifications timed (default 3)")
    parser.add_argument("--out", type=output_folder, default=Path("out/identification"),
                        help="folder of benchmark.json and benchmark.md (default"
                             " out/identification; docs/identification regenerates the"
                             " committed results)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ftsm_fast.core.outputs import publish

    print(publish(args.out, "benchmark", identification_section(args.rounds), markdown))
    return 0


if __name__ == "__main__":
    run_cli(lambda: main(sys.argv[1:]))
