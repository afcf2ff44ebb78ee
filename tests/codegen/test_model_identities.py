"""Symbolic identities any correct Euler–Lagrange model satisfies; the textbook 2-link arm."""

from __future__ import annotations

import numpy as np
import sympy as sp

from codegen.model import derive
from codegen.paper import equal
from ftsm_fast.describe.spec import uniform_spec
from tests.helpers.randoms import random_params, random_state
from tests.helpers.spatial import rk4


def _numeric(model, expr):
    syms = list(model.q) + list(model.qd) + list(model.params)
    return sp.lambdify(syms, expr, "numpy")


def test_mass_matrix_symmetric_positive_definite(arm3_symbolic, rng):
    B = arm3_symbolic.B
    assert (B - B.T).applyfunc(sp.expand) == sp.zeros(3, 3)
    fB = _numeric(arm3_symbolic, B)
    names = arm3_symbolic.spec.param_names
    for _ in range(200):
        p = random_params(rng, 3)
        q, qd = random_state(rng, 3)
        Bv = np.array(fB(*q, *qd, *[p[n] for n in names]), dtype=float)
        assert np.all(np.linalg.eigvalsh(Bv) > 0)


def test_Bdot_minus_2C_is_skew_symmetric_for_m_1_to_4():
    for m in range(1, 5):
        model = derive(uniform_spec(m))
        Bdot = sum((model.B.diff(model.q[k]) * model.qd[k] for k in range(m)), sp.zeros(m, m))
        N = (Bdot - 2 * model.C).applyfunc(sp.expand)
        assert (N + N.T).applyfunc(sp.expand) == sp.zeros(m, m), m


def test_two_link_matches_siciliano_eq_7_82():
    model = derive(uniform_spec(2))
    p = model.p
    a1, l1, l2 = p("a1"), p("l1"), p("l2")
    ml1, ml2, mm2 = p("m_l1"), p("m_l2"), p("m_m2")
    Il1, Il2, Im1, Im2, kr1, kr2, g = (p("I_l1"), p("I_l2"), p("I_m1"), p("I_m2"), p("k_r1"),
                                       p("k_r2"), p("g0"))
    q1, q2 = model.q
    qd1, qd2 = model.qd
    c2, s2 = sp.cos(q2), sp.sin(q2)
    b11 = Il1 + ml1 * l1**2 + kr1**2 * Im1 + Il2 + ml2 * (a1**2 + l2**2 + 2 * a1 * l2 * c2) \
        + Im2 + mm2 * a1**2
    b12 = Il2 + ml2 * (l2**2 + a1 * l2 * c2) + kr2 * Im2
    b22 = Il2 + ml2 * l2**2 + kr2**2 * Im2
    h = -ml2 * a1 * l2 * s2
    C = sp.Matrix([[h * qd2, h * (qd1 + qd2)], [-h * qd1, 0]])
    g1 = (ml1 * l1 + mm2 * a1 + ml2 * a1) * g * sp.cos(q1) + ml2 * l2 * g * sp.cos(q1 + q2)
    g2 = ml2 * l2 * g * sp.cos(q1 + q2)
    for got, want in [(model.B[0, 0], b11), (model.B[0, 1], b12), (model.B[1, 1], b22),
                      (model.g[0], g1), (model.g[1], g2)]:
        assert equal(got, want, model.q)
    for i in range(2):
        for j in range(2):
            assert equal(model.C[i, j], C[i, j], model.q)


def test_free_motion_conserves_energy(arm3_symbolic, rng):
    """RK4 on the generated forward dynamics (u = 0, no friction); T + U from symbolic energy."""
    from ftsm_fast import load_model

    p = random_params(rng, 3)
    model = load_model("arm3", params=p)
    names = arm3_symbolic.spec.param_names
    energy = _numeric(arm3_symbolic, arm3_symbolic.T + arm3_symbolic.U)
    pv = [p[n] for n in names]
    q, qd = random_state(rng, 3)
    zero = np.zeros(3)

    def rhs(x):
        return np.concatenate([x[3:], model.forward_dynamics(x[:3], x[3:], zero)])

    x = np.concatenate([q, qd])
    E0 = energy(*x, *pv)
    dt = 1e-3
    drift = 0.0
    for _ in range(2000):
        x = rk4(rhs, x, dt)
        drift = max(drift, abs(energy(*x, *pv) - E0))
    scale = abs(E0) + abs(energy(*np.zeros(6), *pv))
    assert drift / scale < 1e-8
    assert np.max(np.abs(x[3:])) > 0.1  # it did move
