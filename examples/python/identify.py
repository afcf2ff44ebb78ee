"""Identify a real robot from its logs: the DFKI double pendulum's six runs (four fitted, two held
out), a physically consistent fit, and the identified model loaded like any other.

    python examples/python/identify.py [OUT]   # model/, report.json, report.md, figures in OUT
"""

import sys
from pathlib import Path

import numpy as np

import ftsm_fast
from ftsm_fast.identify.pipeline import identify

spec = Path(__file__).resolve().parent.parent / "identification/double_pendulum/identify.toml"
out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples") / "identified"
report = identify(spec, out)                     # filter, stack, fit, build: a few seconds
held_out = report["metrics"]["validate"]
print(f"held-out torque RMSE per joint {np.round(held_out['rmse'], 4)} N m,"
      f" R² {np.round(held_out['r2'], 3)}")
robot = ftsm_fast.load_model(out / "model")      # its defaults are the estimates
tau = robot.inverse_dynamics(q=[0.3, -0.2], qd=[1.0, 0.5], qdd=[0.0, 2.0])  # friction included
print(f"τ = {tau} N m; friction {robot.friction}")
assert min(report["pseudo_inertia_min_eigenvalue"]) >= -1e-9   # every body a rigid body
assert np.all(np.array(held_out["r2"]) > 0.5)
