"""An independent numeric route to B and n for tests: explicit positions + automatic
differentiation (CasADi AD) of the Lagrangian. It shares nothing with codegen.model but the
physical description: no cos-difference identity, no Christoffel symbols."""

from __future__ import annotations

import casadi as ca
import numpy as np


def lagrangian_dynamics(m: int, params: dict[str, float]):
    """Return a function (q, qd) → (B, n) for the arm with parameter values ``params``."""
    q, qd = ca.SX.sym("q", m), ca.SX.sym("qd", m)
    p = params
    theta = ca.cumsum(q)
    omega = ca.cumsum(qd)
    T, U = 0, 0
    joint = ca.SX.zeros(2)  # position of joint i (where rotor i sits)
    for i in range(m):
        k = i + 1
        com = joint + p[f"l{k}"] * ca.vertcat(ca.cos(theta[i]), ca.sin(theta[i]))
        v_com = ca.jtimes(com, q, qd)
        T += 0.5 * p[f"m_l{k}"] * ca.dot(v_com, v_com) + 0.5 * p[f"I_l{k}"] * omega[i] ** 2
        U += p[f"m_l{k}"] * p["g0"] * com[1]
        v_rotor = ca.jtimes(joint, q, qd)
        carrier = omega[i - 1] if i > 0 else 0
        T += 0.5 * p[f"m_m{k}"] * ca.dot(v_rotor, v_rotor)
        T += 0.5 * p[f"I_m{k}"] * (carrier + p[f"k_r{k}"] * qd[i]) ** 2
        U += p[f"m_m{k}"] * p["g0"] * joint[1]
        joint = joint + p[f"a{k}"] * ca.vertcat(ca.cos(theta[i]), ca.sin(theta[i]))
    L = T - U
    dL_dqd = ca.gradient(L, qd)
    B = ca.jacobian(dL_dqd, qd)
    # Euler–Lagrange with q̈ = 0: n = (∂/∂q ∂L/∂q̇) q̇ − ∂L/∂q
    n = ca.jtimes(dL_dqd, q, qd) - ca.gradient(L, q)
    fn = ca.Function("ref", [q, qd], [B, n])

    def evaluate(qv, qdv):
        B_, n_ = fn(qv, qdv)
        return np.array(B_), np.array(n_).ravel()

    return evaluate
