"""Observer (eqs. 16–18) + law 44 written directly in NumPy from B and n: dense inverse, no CSE,
no LDLᵀ, no Schur complement. It is the independent check of the generated step in the tests and
the law a Pinocchio user would write around ``computeMinverse`` in the benchmarks."""

from __future__ import annotations

import numpy as np


def law44_step(B_inv: np.ndarray, bias: np.ndarray, active, x: dict, g: dict) -> dict:
    """One sample of observer + law 44.

    Parameters
    ----------
    B_inv : ndarray, shape (m, m)
        B(q)⁻¹.
    bias : ndarray, shape (m,)
        n(q, q̇) = C q̇ + g.
    active : sequence of int, length n
    x : dict
        The step's named inputs (``t``, ``q``, ``qd``, ``state``, ``q_ref``, ``qd_ref``,
        ``qdd_ref``, ``e0``, ``dt``).
    g : dict
        Law 44's gains by name.

    Returns
    -------
    dict
        ``u`` (n,), ``state_next`` (2n,) and ``diag``: the diagnostics by name (``s``, ``sd``,
        ``sigma``, ``delta``, ``Dhat``, ``v`` = M0 u: (n,); ``rcond``: (1,)).
    """
    a = list(active)
    k = len(a)
    f = -B_inv @ bias
    M0 = B_inv[np.ix_(a, a)]
    z, dprev = x["state"][:k], x["state"][k:]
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
    S = np.linalg.inv(M0)
    pivots = np.diag(np.linalg.cholesky(S)) ** 2  # LDLᵀ pivots of S = M0⁻¹
    rcond = pivots.min() / np.diag(S).max() if k > 1 else 1.0
    return dict(u=u, state_next=np.concatenate([z_next, delta]),
                diag=dict(s=s, sd=sd, sigma=sigma, delta=delta, Dhat=Dhat, v=v, rcond=[rcond]))
