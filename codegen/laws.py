"""Section III of the paper as SymPy expressions: observer, surfaces, manifolds and control laws.

Every law here is *derived* from its manifold and its reaching law, not copied: each function
returns the quantity the law must place in the controlled acceleration, and the tests substitute it
back into σ̇ to recover the reaching law exactly. Deviations from the printed formulas:

* eq. 43 prints ``k2 |s|^η' sign(s)``; Section IV's σ2(0) and eq. 45 (``k2 η' |·|^{η'-1} s̈``)
  need ``k2 |ṡ|^η' sign(ṡ)``. We follow eq. 45.
* eq. 44 prints the k1 term as ``(k1 γ'/(η' k2)) |ṡ|^{1-η'} |s|^{γ'-1}``; the derivation gives
  ``… |s|^{γ'-1} ṡ`` (a factor ṡ is missing in print).
* eq. 58 needs ``M'^T (M' M'^T)^{-1}``, but M' is m×n with n < m, so M' M'^T is singular. We use
  the least-squares inverse ``M'^+ = (M'^T M')^{-1} M'^T``; the law then cancels only the part
  of the required acceleration that lies in range(M') (see :func:`law58_w`).
* δ̇ in eqs. 31/44: with eq. 21, ``−D̂ + δ̇ = −D`` exactly. A sampled controller has no δ̇; we take
  ``delta_dot_mode`` 0 → δ̇ := 0 (trust D̂, exact once the observer has converged) or 1 → the
  backward difference of δ over one sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp


def sign(x: sp.Expr) -> sp.Expr:
    """sign(), with sign(0) = 0 as in the paper's reaching laws."""
    return sp.sign(x)


def real_pow(x: sp.Expr, num: sp.Expr, den: sp.Expr) -> sp.Expr:
    """Real root x^(num/den) for odd ``den`` (Remark 1): |x|^(num/den) · sign(x)^num.

    For odd den the real den-th root of a negative number exists and has the sign of x raised to
    ``num``. The runtime refuses even denominators, where the real power is undefined.
    """
    num, den = sp.sympify(num), sp.sympify(den)
    return sp.Abs(x) ** (num / den) * sign(x) ** num


def sig_pow(x: sp.Expr, p: sp.Expr) -> sp.Expr:
    """|x|^p sign(x), the sign-preserving power of eqs. 43 and 55."""
    return sp.Abs(x) ** p * sign(x)


def sig_pow_gt1(x: sp.Expr, p: sp.Expr) -> sp.Expr:
    """|x|^p sign(x) written as |x|^(p−1)·x, valid (and 0 at x = 0) for p > 1 (γ', γ'').

    The factor |x|^(p−1) also appears in the manifold's derivative, so CSE shares one pow.
    """
    return sp.Abs(x) ** (p - 1) * x


# --- TSM disturbance observer, eqs. 16–18 ---------------------------------------------------------


def switch(x: sp.Expr, kind: str, width: sp.Expr) -> sp.Expr:
    """Switching function: ``sign`` (the paper), or a ``sat``/``tanh`` layer of ``width``."""
    if kind == "sign":
        return sign(x)
    if kind == "sat":
        return sp.Max(-1, sp.Min(1, x / width))
    if kind == "tanh":
        return sp.tanh(x / width)
    raise ValueError(f"unknown switching function {kind!r}")


def implicit_reaching(x: sp.Expr, lin: sp.Expr, sw: sp.Expr, dt: sp.Expr) -> tuple:
    """Implicit (Acary–Brogliato) Euler step of ẋ = −lin·x − sw·Sgn(x) over one sample dt.

    Solves x⁺(1 + dt·lin) + dt·sw·ξ = x with ξ ∈ Sgn(x⁺) (set-valued sign): ξ = sat(x/(dt·sw)),
    x⁺ = (x − dt·sw·ξ)/(1 + dt·lin). Returns (ξ, x⁺). Unlike sign(x) at a finite rate, ξ lands on
    the manifold in one sample instead of chattering around it, with no width to tune.
    """
    xi = sp.Max(-1, sp.Min(1, x / (dt * sw)))
    return xi, (x - dt * sw * xi) / (1 + dt * lin)


def reaching_law(sigma: sp.Matrix, eps0, alpha1, kind: str, width=None, dt=None) -> sp.Matrix:
    """σ̇ = −ε0 σ − α1 sign σ (eqs. 35/46), or its boundary-layer / implicit discretisation."""
    out = []
    for x in sigma:
        if kind == "implicit":
            xi, x_next = implicit_reaching(x, eps0, alpha1, dt)
            out.append(-eps0 * x_next - alpha1 * xi)
        else:
            out.append(-eps0 * x - alpha1 * switch(x, kind, width))
    return sp.Matrix(out)


def observer(z: sp.Matrix, qd_a: sp.Matrix, eps0, eps1, kind: str = "sign", width=None,
             dt=None) -> tuple:
    """δ = z − q̇ (eq. 16) and D̂ = −ε0 δ − ε1 sign(δ) (eq. 18); ż = D̂ + f + M0 u (eq. 17).

    With ``kind="implicit"`` D̂ = −ε0 δ⁺ − ε1 ξ from :func:`implicit_reaching`: the observer error
    dynamics δ̇ = D̂ − D (eq. 21) discretised implicitly.
    """
    delta = z - qd_a
    Dhat = reaching_law(delta, eps0, eps1, kind, width, dt)
    return delta, Dhat


# --- GSMC surfaces, eqs. 29, 32–33 and 54, 60–61 --------------------------------------------------


def surface(e: sp.Matrix, ed: sp.Matrix, e0: sp.Matrix, phi: sp.Expr, t: sp.Expr) -> tuple:
    """s = e − e(0) e^{−φt} and ṡ = ė + φ e(0) e^{−φt} (eqs. 29/32; 54/60)."""
    decay = sp.exp(-phi * t)
    return e - e0 * decay, ed + phi * e0 * decay


def surface_accel_offset(e0: sp.Matrix, phi: sp.Expr, t: sp.Expr) -> sp.Matrix:
    """s̈ = q̈ − q̈_d − φ² e(0) e^{−φt} (eqs. 33/61): this returns q̈_d + φ² e(0) e^{−φt}."""
    return phi**2 * e0 * sp.exp(-phi * t)


# --- manifolds, eqs. 30, 43, 55 and their time derivatives (per joint, scalar) -------------------


def sigma1(s, sd, mu1, mu2, gamma, eta):
    """σ1 = s + μ1 s^γ + μ2 ṡ^η (eq. 30), with real roots; γ, η given as (num, den) pairs."""
    return s + mu1 * real_pow(s, *gamma) + mu2 * real_pow(sd, *eta)


def sigma1_dot(s, sd, sdd, mu1, mu2, gamma, eta):
    """σ̇1 = ṡ + μ1 γ s^{γ−1} ṡ + μ2 η ṡ^{η−1} s̈ (eq. 34), real roots."""
    g_num, g_den = sp.sympify(gamma)
    e_num, e_den = sp.sympify(eta)
    return (sd + mu1 * (g_num / g_den) * real_pow(s, g_num - g_den, g_den) * sd
            + mu2 * (e_num / e_den) * real_pow(sd, e_num - e_den, e_den) * sdd)


def sigma2(s, sd, k1, k2, gamma_p, eta_p):
    """σ2 = s + k1 |s|^γ' sign(s) + k2 |ṡ|^η' sign(ṡ) (eq. 43 as eq. 45 and Section IV use it)."""
    return s + k1 * sig_pow_gt1(s, gamma_p) + k2 * sig_pow(sd, eta_p)


def sigma2_dot(s, sd, sdd, k1, k2, gamma_p, eta_p):
    """σ̇2 = ṡ + k1 γ' |s|^{γ'−1} ṡ + k2 η' |ṡ|^{η'−1} s̈ (eq. 45)."""
    return (sd + k1 * gamma_p * sp.Abs(s) ** (gamma_p - 1) * sd
            + k2 * eta_p * sp.Abs(sd) ** (eta_p - 1) * sdd)


def sigma3(s1, sd1, k3, k4, gamma_pp):
    """σ3 = s1 + k3 |s1|^γ'' sign(s1) + k4 ṡ1 (eq. 55)."""
    return s1 + k3 * sig_pow_gt1(s1, gamma_pp) + k4 * sd1


def sigma3_dot(s1, sd1, sdd1, k3, k4, gamma_pp):
    """σ̇3 = ṡ1 + k3 γ'' |s1|^{γ''−1} ṡ1 + k4 s̈1."""
    return sd1 + k3 * gamma_pp * sp.Abs(s1) ** (gamma_pp - 1) * sd1 + k4 * sdd1


# --- control laws: the acceleration each law must produce -----------------------------------------
# For the braked laws the returned v is the required M0 u, so u = M0⁻¹ v (eqs. 31, 44).


def law31_v(s, sd, f, qdd_d, Dhat, delta_dot, offset, reach, gains) -> sp.Matrix:
    """M0 u of eq. 31, derived from σ̇1 = reach (eq. 35: reach = −ε0 σ1 − α1 sign σ1) with
    D = D̂ − δ̇ (eq. 21)."""
    mu1, mu2 = gains["mu1"], gains["mu2"]
    g_num, g_den = sp.sympify(gains["gamma"])
    e_num, e_den = sp.sympify(gains["eta"])
    out = []
    for i in range(s.rows):
        lin = -sd[i] - mu1 * (g_num / g_den) * real_pow(s[i], g_num - g_den, g_den) * sd[i]
        scale = real_pow(sd[i], e_den - e_num, e_den) / (mu2 * e_num / e_den)
        out.append(-f[i] + qdd_d[i] - Dhat[i] + delta_dot[i] + offset[i] + scale * (lin + reach[i]))
    return sp.Matrix(out)


def law44_v(s, sd, f, qdd_d, Dhat, delta_dot, offset, reach, gains) -> sp.Matrix:
    """M0 u2 of eq. 44, derived from σ̇2 = reach (eq. 46: reach = −ε0 σ2 − α1 sign σ2) with
    D = D̂ − δ̇ (eq. 21)."""
    k1, k2, gamma_p, eta_p = gains["k1"], gains["k2"], gains["gamma_p"], gains["eta_p"]
    out = []
    for i in range(s.rows):
        lin = -sd[i] - k1 * gamma_p * sp.Abs(s[i]) ** (gamma_p - 1) * sd[i]
        scale = sp.Abs(sd[i]) ** (1 - eta_p) / (eta_p * k2)
        out.append(-f[i] + qdd_d[i] - Dhat[i] + delta_dot[i] + offset[i] + scale * (lin + reach[i]))
    return sp.Matrix(out)


# --- baselines on the same observer (not from the paper) ------------------------------------------


def law_smc_v(e, ed, f, qdd_d, Dhat, delta_dot, reach, lam) -> sp.Matrix:
    """Conventional SMC: s = ė + λ e with ṡ = reach; M0 u = −f + q̈_d − λ ė − D̂ + δ̇ + reach."""
    return -f + qdd_d - lam * ed - Dhat + delta_dot + reach


def law_ctc_v(e, ed, f, qdd_d, Dhat, delta_dot, kp, kd) -> sp.Matrix:
    """Computed-torque PD with observer: M0 u = q̈_d − K_p e − K_d ė − f − D̂ + δ̇."""
    return qdd_d - kp * e - kd * ed - f - Dhat + delta_dot


@dataclass(frozen=True)
class Terms:
    """What a braked law is built from, per active joint (n×1 matrices) and its gains by name."""

    e: sp.Matrix
    ed: sp.Matrix
    e0: sp.Matrix
    t: sp.Expr
    f: sp.Matrix          # f_a, the drift of the active joints
    qdd_d: sp.Matrix
    Dhat: sp.Matrix
    delta_dot: sp.Matrix
    gains: dict


@dataclass(frozen=True)
class BrakedLaw:
    """A braked-case law: its sliding variable (s, ṡ), its manifold σ(s, ṡ), whether it has a
    reaching law σ̇ = reach, and the acceleration v = M0 u it demands."""

    surface: Callable[[Terms], tuple[sp.Matrix, sp.Matrix]]
    manifold: Callable[[sp.Matrix, sp.Matrix, dict], list]
    acceleration: Callable[[Terms, sp.Matrix, sp.Matrix, sp.Matrix | None], sp.Matrix]
    reaches: bool = True


def _gsmc(x: Terms):
    return surface(x.e, x.ed, x.e0, x.gains["phi"], x.t)


def _exponents(g: dict) -> dict:
    """Law 31's gains with γ and η as (num, den) pairs."""
    return dict(g, gamma=(g["gamma_num"], g["gamma_den"]), eta=(g["eta_num"], g["eta_den"]))


def _law31_manifold(s, sd, g):
    g = _exponents(g)
    return [sigma1(s[i], sd[i], g["mu1"], g["mu2"], g["gamma"], g["eta"]) for i in range(s.rows)]


def _law31_acceleration(x: Terms, s, sd, reach):
    offset = surface_accel_offset(x.e0, x.gains["phi"], x.t)
    return law31_v(s, sd, x.f, x.qdd_d, x.Dhat, x.delta_dot, offset, reach, _exponents(x.gains))


def _law44_acceleration(x: Terms, s, sd, reach):
    offset = surface_accel_offset(x.e0, x.gains["phi"], x.t)
    return law44_v(s, sd, x.f, x.qdd_d, x.Dhat, x.delta_dot, offset, reach, x.gains)


#: The braked laws by the registry's ``law`` name (codegen/controllers.py).
BRAKED_LAWS = {
    "44": BrakedLaw(_gsmc, lambda s, sd, g: [
        sigma2(s[i], sd[i], g["k1"], g["k2"], g["gamma_p"], g["eta_p"]) for i in range(s.rows)],
        _law44_acceleration),
    "31": BrakedLaw(_gsmc, _law31_manifold, _law31_acceleration),
    "smc": BrakedLaw(lambda x: (x.ed + x.gains["lam"] * x.e, x.ed), lambda s, sd, g: list(s),
                     lambda x, s, sd, reach: law_smc_v(x.e, x.ed, x.f, x.qdd_d, x.Dhat,
                                                       x.delta_dot, reach, x.gains["lam"])),
    "ctc": BrakedLaw(lambda x: (x.e, x.ed), lambda s, sd, g: [sp.Integer(0)] * s.rows,
                     lambda x, s, sd, reach: law_ctc_v(x.e, x.ed, x.f, x.qdd_d, x.Dhat,
                                                       x.delta_dot, x.gains["kp"],
                                                       x.gains["kd"]), reaches=False),
}


def k5_gain(sigma: sp.Matrix, k4: sp.Expr) -> sp.Expr:
    """k5 = k4 (σ3ᵀ sign σ3 − ‖σ3‖) (eq. 59) = k4 (‖σ3‖₁ − ‖σ3‖₂) ≥ 0."""
    l1 = sum((x * sign(x) for x in sigma), sp.Integer(0))
    l2 = sp.sqrt(sum((x**2 for x in sigma), sp.Integer(0)))
    return k4 * (l1 - l2)


def law58_w(s1, sd1, f, qdd_d, offset, sigma, h1_hat, gains) -> sp.Matrix:
    """The acceleration w that eq. 58 asks M'u to equal, from σ̇3 of eq. 62.

    u3 = M'^+ w. Only the projection of w onto range(M') is produced: with P = M' M'^+,
    σ̇3 = −k4 sign(σ3) ĥ1 + k4 D̄ − k5 sign(σ3) + k4 (P − I) w, so the printed eq. 62 holds
    exactly only where w ∈ range(M') (e.g. never for a generic 3-joint reference with n = 2).
    """
    k3, k4, gamma_pp = gains["k3"], gains["k4"], gains["gamma_pp"]
    k5 = k5_gain(sigma, k4)
    out = []
    for i in range(s1.rows):
        sg = sign(sigma[i])
        inner = (-sd1[i] - k3 * gamma_pp * sp.Abs(s1[i]) ** (gamma_pp - 1) * sd1[i]
                 - k4 * sg * h1_hat - k5 * sg)
        out.append(-f[i] + qdd_d[i] + offset[i] + inner / k4)
    return sp.Matrix(out)


def h1_rate(sigma: sp.Matrix, k4: sp.Expr) -> sp.Expr:
    """ĥ̇1 = k4 ‖σ3‖ (eq. 56)."""
    return k4 * sp.sqrt(sum((x**2 for x in sigma), sp.Integer(0)))


# --- trajectory tracking through one actuator (ours, from eqs. 43–46) -----------------------------
# The surface couples every joint's error through a time-varying row K(t) = [K_q, K_v] (the
# TVLQR gain of the trajectory, so σ is the direction the optimal feedback acts along): the
# position part p = K_q·e takes eq. 43's fast-terminal term, the velocity part v = K_v·ė is
# linear (η' = 1). K̇ is left out of σ̇: the schedule is held over each sample.


def coupled_surface(p: sp.Expr, v: sp.Expr, k1, gamma_p) -> sp.Expr:
    """σ = p + k1 |p|^γ' sign(p) + v (eq. 43 with s := p and k2 ṡ := v)."""
    return p + k1 * sig_pow_gt1(p, gamma_p) + v


def coupled_surface_dot(p, pd, vd, k1, gamma_p) -> sp.Expr:
    """σ̇ = (1 + k1 γ' |p|^{γ'−1}) ṗ + v̇ with ṗ = K_q·ė and v̇ = K_v·ë (K held)."""
    return (1 + k1 * gamma_p * sp.Abs(p) ** (gamma_p - 1)) * pd + vd


def tracker_u(p, pd, Kv: sp.Matrix, f: sp.Matrix, b: sp.Matrix, Dhat: sp.Matrix,
              qdd_ref: sp.Matrix, reach: sp.Expr, gains: dict, blend=0) -> sp.Expr:
    """u: the one torque with σ̇ = reach, for q̈ = f + b u + D (b the actuated column
    of B⁻¹, D estimated by D̂), derived from :func:`coupled_surface_dot`. ``blend`` w moves
    the divisor K_v·b to (1 − w) K_v·b + w: where a linear feedback replaces the law (w = 1)
    it stays finite whatever K_v·b."""
    den = (1 - blend) * (Kv.T * b)[0, 0] + blend
    drift = (Kv.T * (f + Dhat - qdd_ref))[0, 0]
    lin = (1 + gains["k1"] * gains["gamma_p"] * sp.Abs(p) ** (gains["gamma_p"] - 1)) * pd
    return (reach - lin - drift) / den
