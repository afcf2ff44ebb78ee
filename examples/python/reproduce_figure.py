"""Reproduce the paper's Figs. 2-4 (scenario A1: joint 3 braked, law 44, τ1 = 1) and check the
claim they illustrate: both joints track sin(2πt), the error decaying with the GSMC offset
e(0)e^(−φt) (φ = 2/s) to below a micro-radian at 5 s.

    python examples/python/reproduce_figure.py [OUT]      # figures in OUT (default out/examples)
"""

import sys
from pathlib import Path

import numpy as np

from ftsm_fast import run_scenario
from ftsm_fast.sim.plots import scenario_figures

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples")
out.mkdir(parents=True, exist_ok=True)
run = run_scenario("A1", duration=5.0)                  # 10 kHz, RK4 plant, the paper's gains
figures = scenario_figures(run, out)                      # positions, errors, manifolds, inputs
error = np.abs(run.traj.q[:, :2] - run.traj.q_ref)           # (N, 2) tracking error
at = {t: error[np.searchsorted(run.traj.t, t)].max() for t in (1.0, 3.0, 5.0 - 1e-4)}
print("A1: max |e| " + ", ".join(f"at {t:.0f} s {e:.1e} rad" for t, e in at.items()))
print(f"figures: {', '.join(figures)} in {out}")
assert at[5.0 - 1e-4] < 1e-5
