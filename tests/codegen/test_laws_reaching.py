"""Each control law, substituted into its manifold's derivative, gives its reaching law exactly.

The plant is the paper's active dynamics: s̈ = M0 u + D + f − q̈_d − φ² e(0) e^{−φt} (eq. 33) with
D = D̂ − δ̇ (eq. 21). Signs of s and ṡ are fixed per case so that |·| and sign() are resolved
symbolically; every sign combination is checked.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import sympy as sp

from codegen import laws

s_, sd_ = sp.symbols("s sd", positive=True)
f, qdd_d, Dhat, delta_dot, offset = sp.symbols("f qdd_d Dhat delta_dot offset", real=True)
eps0, eps1, alpha1, k1, k2, mu1, mu2 = sp.symbols("eps0 eps1 alpha1 k1 k2 mu1 mu2", positive=True)
gamma_p, eta_p = sp.symbols("gamma_p eta_p", positive=True)
SIGNS = list(itertools.product((1, -1), repeat=2))


def M(x):
    return sp.Matrix([x])


def sddot(v):
    """s̈ for M0 u = v (the laws return v; u = M0⁻¹ v)."""
    D = Dhat - delta_dot
    return v + D + f - qdd_d - offset


@pytest.mark.parametrize("ss, sds", SIGNS)
def test_law44_gives_reaching_law_46(ss, sds):
    s, sd = ss * s_, sds * sd_
    sigma = laws.sigma2(s, sd, k1, k2, gamma_p, eta_p)
    gains = dict(eps0=eps0, alpha1=alpha1, k1=k1, k2=k2, gamma_p=gamma_p, eta_p=eta_p)
    reach = laws.reaching_law(M(sigma), eps0, alpha1, "sign")
    v = laws.law44_v(M(s), M(sd), M(f), M(qdd_d), M(Dhat), M(delta_dot), M(offset), reach,
                     gains)[0]
    sigma_dot = laws.sigma2_dot(s, sd, sddot(v), k1, k2, gamma_p, eta_p)
    reaching = -eps0 * sigma - alpha1 * sp.sign(sigma)
    assert sp.simplify(sp.powsimp(sp.expand(sigma_dot - reaching), force=True)) == 0


@pytest.mark.parametrize("ss, sds", SIGNS)
@pytest.mark.parametrize("gamma, eta", [((5, 3), (3, 5)), ((7, 5), (4, 5)), ((9, 7), (1, 3)),
                                        ((2, 1), (1, 1))])
def test_law31_gives_reaching_law_35_with_real_roots(ss, sds, gamma, eta):
    s, sd = ss * s_, sds * sd_
    sigma = laws.sigma1(s, sd, mu1, mu2, gamma, eta)
    gains = dict(eps0=eps0, alpha1=alpha1, mu1=mu1, mu2=mu2, gamma=gamma, eta=eta)
    reach = laws.reaching_law(M(sigma), eps0, alpha1, "sign")
    v = laws.law31_v(M(s), M(sd), M(f), M(qdd_d), M(Dhat), M(delta_dot), M(offset), reach,
                     gains)[0]
    sigma_dot = laws.sigma1_dot(s, sd, sddot(v), mu1, mu2, gamma, eta)
    reaching = -eps0 * sigma - alpha1 * sp.sign(sigma)
    assert sp.simplify(sp.powsimp(sp.expand(sigma_dot - reaching), force=True)) == 0


def test_real_root_is_the_real_cube_root():
    x = sp.Symbol("x", positive=True)
    # (−8)^(2/3) = 4 and (−8)^(1/3) = −2 in the real-root convention (Remark 1)
    assert laws.real_pow(sp.Integer(-8), 2, 3) == 4
    assert laws.real_pow(sp.Integer(-8), 1, 3) == -2
    assert laws.real_pow(-x, 5, 3) == -x ** sp.Rational(5, 3)


def test_observer_error_dynamics_eq_20():
    """δ̇ = ż − q̈ with ż of eq. 17 and q̈ = M0u + D + f gives −ε0 δ − ε1 sign δ − D."""
    z, qd, D, M0u = sp.symbols("z qd D M0u", real=True)
    delta, Dh = laws.observer(M(z), M(qd), eps0, eps1)
    zdot = Dh[0] + f + M0u
    qdd = M0u + D + f
    assert sp.expand(zdot - qdd - (-eps0 * delta[0] - eps1 * sp.sign(delta[0]) - D)) == 0


def test_law58_cancels_exactly_the_part_in_range_of_Mprime():
    """σ̇3 = (eq. 62) + k4 (P − I) w with P = M′M′⁺: exact in range(M′), not outside it."""
    m, n = 3, 2
    k3, k4, gamma_pp, h1 = sp.symbols("k3 k4 gamma_pp h1", positive=True)
    Mp = sp.Matrix(m, n, lambda i, j: sp.Symbol(f"M{i}{j}", real=True))
    s1 = sp.Matrix([sp.Symbol(f"s{i}", positive=True) for i in range(m)])
    sd1 = sp.Matrix([sp.Symbol(f"sd{i}", positive=True) for i in range(m)])
    fv = sp.Matrix(sp.symbols("f0:3", real=True))
    qddv = sp.Matrix(sp.symbols("qdd0:3", real=True))
    offv = sp.Matrix(sp.symbols("off0:3", real=True))
    Dbar = sp.Matrix(sp.symbols("D0:3", real=True))
    sigma = sp.Matrix([laws.sigma3(s1[i], sd1[i], k3, k4, gamma_pp) for i in range(m)])
    gains = dict(k3=k3, k4=k4, gamma_pp=gamma_pp)
    w = laws.law58_w(s1, sd1, fv, qddv, offv, sigma, h1, gains)
    pinv = (Mp.T * Mp).inv() * Mp.T
    Mu = Mp * (pinv * w)
    sdd1 = Mu + Dbar + fv - qddv - offv
    k5 = laws.k5_gain(sigma, k4)
    for i in range(m):
        sig_dot = laws.sigma3_dot(s1[i], sd1[i], sdd1[i], k3, k4, gamma_pp)
        eq62 = -k4 * sp.sign(sigma[i]) * h1 + k4 * Dbar[i] - k5 * sp.sign(sigma[i])
        assert sp.simplify(sig_dot - eq62 - k4 * (Mu[i] - w[i])) == 0
    # The residual (P − I) w vanishes for w in range(M′) and not in general.
    c = sp.Matrix(sp.symbols("c0:2", real=True))
    assert sp.simplify(Mp * (pinv * (Mp * c)) - Mp * c) == sp.zeros(m, 1)
    residual = (Mu - w).subs({sym: k + 2 for k, sym in enumerate(sorted(Mu.free_symbols, key=str))})
    assert residual != sp.zeros(m, 1)


def test_schur_complement_is_inverse_of_M0():
    """S = B_aa − B_ap B_pp⁻¹ B_pa equals M0⁻¹ for M0 = (B⁻¹)_aa (used by the step)."""
    b = sp.symbols("b00 b01 b02 b11 b12 b22", real=True)
    B = sp.Matrix([[b[0], b[1], b[2]], [b[1], b[3], b[4]], [b[2], b[4], b[5]]])
    M0 = B.inv()[:2, :2]
    S = B[:2, :2] - B[:2, 2:] * B[2:, 2:].inv() * B[2:, :2]
    assert (M0 * S).applyfunc(sp.cancel) == sp.eye(2)


def test_implicit_reaching_step_solves_the_inclusion():
    """x⁺(1 + T ε0) + T α1 ξ = x with ξ ∈ Sgn(x⁺): on the manifold in one step when |x| ≤ T α1."""
    x = sp.Symbol("x", real=True)
    T, e0, a1 = 1e-3, 2.0, 2.9
    xi_e, xn_e = laws.implicit_reaching(x, e0, a1, T)
    for xv in (-1.0, -0.004, -0.0029, -1e-5, 0.0, 2e-4, 0.0029, 0.5):
        xi, xn = float(xi_e.subs(x, xv)), float(xn_e.subs(x, xv))
        assert xn * (1 + T * e0) + T * a1 * xi == pytest.approx(xv, abs=1e-15)
        on_manifold = abs(xn) < 1e-15  # zero up to roundoff
        if not on_manifold:
            assert xi == np.sign(xn)
        else:
            assert -1.0 <= xi <= 1.0
        assert on_manifold == (abs(xv) <= T * a1)
