"""Observer (eqs. 16–18) + law 44 written directly in NumPy from B and n: dense inverse, no CSE,
no LDLᵀ, no Schur complement. It is the independent check of the generated step in the tests and
the law a Pinocchio user would write around ``computeMinverse`` in the benchmarks."""

from __future__ import annotations

import numpy as np


def law44_step(Binv: np.ndarray, n: np.ndarray, active, x: dict, g: dict) -> dict:
    """One sample from B⁻¹ and n = C q̇ + g; ``x`` holds the step's named inputs, ``g`` its gains."""
    a = list(active)
    k = len(a)
    f = -Binv @ n
    M0 = Binv[np.ix_(a, a)]
    z, dprev = x["obs"][:k], x["obs"][k:]
    delta = z - x["qd"][a]
    Dhat = -g["eps0"] * delta - g["eps1"] * np.sign(delta)
    decay = np.exp(-g["phi"] * x["t"])
    s = x["q"][a] - x["q_ref"] - x["e0"] * decay
    sd = x["qd"][a] - x["qd_ref"] + g["phi"] * x["e0"] * decay
    sigma = s + g["k1"] * np.abs(s) ** g["gamma_p"] * np.sign(s) \
        + g["k2"] * np.abs(sd) ** g["eta_p"] * np.sign(sd)
    ddot = g["delta_dot_mode"] * (delta - dprev) / x["dt"]
    inner = -sd - g["k1"] * g["gamma_p"] * np.abs(s) ** (g["gamma_p"] - 1) * sd \
        - g["eps0"] * sigma - g["alpha1"] * np.sign(sigma)
    v = -f[a] + x["qdd_ref"] - Dhat + ddot + g["phi"] ** 2 * x["e0"] * decay \
        + np.abs(sd) ** (1 - g["eta_p"]) / (g["eta_p"] * g["k2"]) * inner
    u = np.linalg.solve(M0, v)
    z_next = z + x["dt"] * (Dhat + f[a] + M0 @ u)
    return dict(u=u, obs_next=np.concatenate([z_next, delta]),
                diag=np.concatenate([s, sd, sigma, delta, Dhat]))
