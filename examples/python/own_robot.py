"""Your own URDF end to end: build its kernels, load them, check them, track a sine with law 44
in the compiled loop, save the signals, and call the generated C step from Python.

    python examples/python/own_robot.py [OUT]   # the model, run.csv in OUT (default out/examples)
"""

import subprocess
import sys
from pathlib import Path

import numpy as np

import ftsm_fast

urdf = Path(__file__).resolve().parent.parent / "robots" / "two_link.urdf"
out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples")
subprocess.run([sys.executable, "-m", "codegen", "build", "--model", str(urdf), "--out",
                str(out / "models"), "--replace"], check=True)     # a few seconds: 2 joints
robot = ftsm_fast.load_model(out / "models" / "two_link")
q = np.array([0.3, -0.4])
B = robot.mass_matrix(q)                                   # (2, 2), symmetric positive definite
assert np.allclose(B, B.T) and np.all(np.linalg.eigvalsh(B) > 0)
run = ftsm_fast.run_scenario("track", model=robot, duration=4.0)   # home + 0.2 sin(π t / 2)
run.traj.to_dataframe().to_csv(out / "run.csv", index=False)      # every signal, by name
rms = np.sqrt(np.mean((run.traj.q - run.traj.q_ref)[run.traj.t >= 2.0] ** 2, axis=0))
step = robot.py_call("step")                               # the generated C, compiled once
print(f"two_link: RMS error over the last 2 s {rms} rad; py_call step of {step.kernel}")
assert np.all(rms < 1e-3)
