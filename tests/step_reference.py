"""Test helpers: realistic random inputs for the step kernels and a plain NumPy re-implementation
of the paper's observer + law 44 (dense inverses, no CSE, no LDLᵀ, no Schur complement)."""

from __future__ import annotations

import numpy as np
import sympy as sp

PAPER_GAINS_44 = dict(eps0=2.0, eps1=5.2, alpha1=2.9, k1=1.0, k2=0.4, gamma_p=5 / 3, eta_p=1.0,
                      phi=2.0, delta_dot_mode=0.0)


def gains_vector(names, values: dict) -> np.ndarray:
    return np.array([float(values[n]) for n in names])


def random_step_inputs(rng, model, *, mode: float = 0.0, eta_p: float = 1.0) -> dict:
    """Named inputs of the braked step for a generated model (passive joints at rest)."""
    m, n = model.m, model.n
    q = rng.uniform(-np.pi, np.pi, m)
    qd = rng.uniform(-3, 3, m)
    qd[list(model.passive)] = 0.0
    gains = dict(PAPER_GAINS_44, delta_dot_mode=mode, eta_p=eta_p)
    return dict(
        t=float(rng.uniform(0, 2)), q=q, qd=qd, obs=rng.uniform(-2, 2, 2 * n),
        q_ref=rng.uniform(-1, 1, n), qd_ref=rng.uniform(-6, 6, n), qdd_ref=rng.uniform(-40, 40, n),
        e0=rng.uniform(-1, 1, n), gains=gains_vector(model.manifest["gains"]["step"], gains),
        params=model.params.copy(), dt=1e-3,
    )


def symbolic_dynamics(model_sym, params):
    """(q, qd) → (B, n) by lambdify of the symbolic model (direct SymPy evaluation)."""
    vals = dict(zip(model_sym.params, params, strict=True))
    syms = list(model_sym.q) + list(model_sym.qd)
    fn = sp.lambdify(syms, [model_sym.B.subs(vals), model_sym.n.subs(vals)], "numpy")

    def evaluate(q, qd):
        B, nb = fn(*q, *qd)
        return np.array(B, dtype=float), np.array(nb, dtype=float).ravel()

    return evaluate


def reference_step(dyn, active, x: dict, gain_names) -> dict:
    """Observer (eqs. 16–18) + law 44 as the derivation gives it, in NumPy."""
    g = dict(zip(gain_names, x["gains"], strict=True))
    a = list(active)
    n = len(a)
    B, nb = dyn(x["q"], x["qd"])
    Binv = np.linalg.inv(B)
    f = -Binv @ nb
    M0 = Binv[np.ix_(a, a)]
    z, dprev = x["obs"][:n], x["obs"][n:]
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
