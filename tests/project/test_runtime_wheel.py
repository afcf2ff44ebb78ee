"""The runtime wheel without extras: a fresh virtual environment gets numpy, numba and matplotlib
only, no SymPy and no CasADi, and it loads the built-in model, runs a step and a closed loop."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: a fresh virtual environment or install of its own (a minute): docs/getting_started.md
pytestmark = pytest.mark.packaging

REPO = Path(__file__).resolve().parents[2]

PROBE = textwrap.dedent("""
    import importlib.util, numpy as np, ftsm_fast
    from ftsm_fast.sim.experiments import run_scenario
    from ftsm_fast.core.gains import gain_vector
    for absent in ("sympy", "casadi"):
        assert importlib.util.find_spec(absent) is None, absent
    arm = ftsm_fast.load_model("arm3")
    u, state_next, diag, fault = arm.output_buffers("step")
    arm.step_kernel(0.0, np.array([0.5, 0.0, 0.0]), np.zeros(3), np.array([1.0, 1.0, 0, 0]),
                    np.zeros(2), np.zeros(2), np.zeros(2), np.array([0.5, 0.0]),
                    gain_vector(arm, "step"), arm.params, 1e-4, u, state_next, diag, fault)
    assert fault[0] == 0 and np.all(np.isfinite(u)) and np.any(u != 0)
    run = run_scenario("A1", duration=0.01)
    assert run.traj.q.shape == (100, 3)
    try:
        ftsm_fast.load_model("arm3", backend="casadi")
    except ftsm_fast.SpecError as exc:
        assert "pip install 'ftsm-fast[casadi]'" in str(exc)
    else:
        raise AssertionError("casadi backend without casadi")
    print("ok")
""")


def test_runtime_wheel_without_extras_needs_neither_sympy_nor_casadi(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path / "dist"), str(REPO)], check=True,
                   capture_output=True, text=True)
    wheel = next((tmp_path / "dist").glob("ftsm_fast-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)],
                         capture_output=True, text=True)
    assert pip.returncode == 0, pip.stderr[-3000:]
    out = subprocess.run([str(venv / "bin" / "python"), "-c", PROBE], cwd=tmp_path,
                         capture_output=True, text=True,
                         env={"PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": str(tmp_path / "nc"),
                              "HOME": str(tmp_path)})
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "ok"
