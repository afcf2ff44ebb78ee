"""Test helpers: realistic random inputs for the step kernels, SymPy-evaluated dynamics, and the
plain NumPy observer + law 44 on top of them."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ftsm_fast.core.gains import gain_vector
from ftsm_fast.testing.numpy_reference import law44_step


def random_step_inputs(rng, model, *, mode: float = 0.0, eta_p: float = 1.0) -> dict:
    """Named inputs of the braked step for a generated model (passive joints at rest)."""
    m, n = model.m, model.n
    q = rng.uniform(-np.pi, np.pi, m)
    qd = rng.uniform(-3, 3, m)
    qd[list(model.passive)] = 0.0
    return dict(
        t=float(rng.uniform(0, 2)), q=q, qd=qd, state=rng.uniform(-2, 2, 2 * n),
        q_ref=rng.uniform(-1, 1, n), qd_ref=rng.uniform(-6, 6, n), qdd_ref=rng.uniform(-40, 40, n),
        e0=rng.uniform(-1, 1, n),
        gains=gain_vector(model, "step", dict(delta_dot_mode=mode, eta_p=eta_p)),
        params=model.params.copy(), dt=1e-3,
    )


def symbolic_dynamics(model_sym, params):
    """(q, qd) → (B, n) by lambdify of the symbolic model (direct SymPy evaluation)."""
    vals = dict(zip(model_sym.params, params, strict=True))
    syms = list(model_sym.q) + list(model_sym.qd)
    fn = sp.lambdify(syms, [model_sym.B.subs(vals), model_sym.bias.subs(vals)], "numpy")

    def evaluate(q, qd):
        B, nb = fn(*q, *qd)
        return np.array(B, dtype=float), np.array(nb, dtype=float).ravel()

    return evaluate


def reference_step(dyn, model, x: dict) -> dict:
    """Observer + law 44 in plain NumPy (ftsm_fast.testing.numpy_reference) on SymPy-evaluated B, n;
    ``diag`` concatenated in the layout the model's registry gives for ``step``."""
    B, nb = dyn(x["q"], x["qd"])
    entry = model.controllers["step"]
    out = law44_step(np.linalg.inv(B), nb, model.active, x,
                     dict(zip(entry.gain_vector, x["gains"], strict=True)))
    out["diag"] = np.concatenate([out["diag"][name] for name, _ in entry.diag])
    return out
