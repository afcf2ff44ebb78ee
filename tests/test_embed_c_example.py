"""examples/c closes scenario A1 in plain C (generated step + generated forward dynamics + RK4)
and agrees with the Python simulator to 1e-9."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from ftsm_fast.experiments import run_scenario

REPO = Path(__file__).resolve().parent.parent
GEN = REPO / "generated" / "arm3" / "c"


def test_c_closed_loop_matches_python_simulator(tmp_path):
    exe = tmp_path / "closed_loop"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", f"-I{GEN}",
                    str(REPO / "examples" / "c" / "closed_loop.c"), str(GEN / "arm3.c"), "-lm",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe), "1.0"], capture_output=True, text=True, check=True)
    assert "median" in proc.stderr and "ns" in proc.stderr  # per-step time in C
    rows = np.loadtxt(proc.stdout.splitlines(), delimiter=",", skiprows=1)
    run = run_scenario("A1", duration=1.0)
    assert rows.shape == (len(run.traj.t), 9)
    assert np.max(np.abs(rows[:, 0] - run.traj.t)) < 1e-12
    assert np.max(np.abs(rows[:, 1:4] - run.traj.q)) < 1e-9
    assert np.max(np.abs(rows[:, 4:7] - run.traj.qd)) < 1e-9
    u_scale = np.max(np.abs(run.traj.u))
    assert np.max(np.abs(rows[:, 7:9] - run.traj.u)) < 1e-9 * u_scale
