"""Identify a real robot from its logs: the DFKI double pendulum's six runs, a physically
consistent fit, and the identified model loaded like any other (``identify(spec, out, cv=True)``
or ``--cv`` on the command line adds the leave-one-log-out held-out figures: about a minute).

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
fitted = report["metrics"]["fit"]
print(f"torque RMSE per joint {np.round(fitted['rmse'], 4)} N m, R² {np.round(fitted['r2'], 3)}"
      " on the six logs")
robot = ftsm_fast.load_model(out / "model")      # its defaults are the estimates
tau = robot.inverse_dynamics(q=[0.3, -0.2], qd=[1.0, 0.5], qdd=[0.0, 2.0])  # friction included
print(f"τ = {tau} N m; friction {robot.friction}")
assert min(report["pseudo_inertia_min_eigenvalue"]) >= -1e-9   # every body a rigid body
assert np.all(np.array(fitted["r2"]) > 0.5)
