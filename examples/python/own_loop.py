"""The controller in your own loop: law 44 (observer + NSFTSM) on the paper's arm, the plant a
semi-implicit Euler integration of the model's own forward dynamics at 1 kHz, joint 3 braked.

    python examples/python/own_loop.py
"""

import numpy as np

import ftsm_fast

arm = ftsm_fast.load_model("arm3")
dt, w = 1e-3, 2 * np.pi
ctrl = arm.controller("step", gains={"eps1": 6.0}, dt=dt)   # a gain override, checked
q, qd = np.array([0.5, 0.0, 0.0]), np.zeros(3)
ctrl.reset(q, qd)                                             # z(0), e(0), the clock
for k in range(4000):                                         # 4 s
    t = k * dt
    s, c = np.sin(w * t), np.cos(w * t)
    u = ctrl(q, qd, t, np.full(2, s), np.full(2, w * c), np.full(2, -w * w * s))  # never raises
    qdd = arm.forward_dynamics(q, qd, np.append(u, 0.0)) * [1, 1, 0]   # the brake holds joint 3
    qd = qd + dt * qdd
    q = q + dt * qd
error = np.abs(q[:2] - np.sin(w * 4.0)).max()
print(f"fault {ctrl.fault}; |e| at 4 s = {error:.2e} rad; σ = {ctrl.diagnostics()['sigma']}")
assert ctrl.fault == 0 and error < 0.02
