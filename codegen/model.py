"""Euler–Lagrange dynamics of a planar m-link arm with geared motors (Siciliano §7.2).

Paper eqs. 1–8 and 51. Parameters stay symbolic, so one derivation serves a plant and a controller
with different values (the known/unknown split of eqs. 3–5).

Kinetic energy is written with the identity u_j · u_k = cos(θ_k − θ_j) for the unit vectors of the
links (θ_i = q_1 + … + q_i). B then comes out directly in the normal form of the paper's printed
entries (cosines of sums of relative joint angles), with no ``simplify()`` of whole matrices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from ftsm_fast.core.parameters import LINK_FIELDS
from ftsm_fast.describe.spec import ArmSpec


@dataclass
class Dynamics:
    """Symbolic dynamics of a model, whatever its description (planar arm or spatial chain).

    Attributes hold SymPy objects: joint positions ``q`` and velocities ``qd`` (m×1), the parameter
    symbols ``params`` (flattened order), ``B`` (inertia, eq. 1, m×m), ``C`` (Christoffel Coriolis
    matrix, m×m), ``g`` (gravity, m×1) and ``bias`` = n(q, q̇) = C q̇ + g (eq. 4, m×1). ``defs``
    lists named intermediates ``(symbol, expression)`` in dependency order that these matrices
    may refer to (empty for the planar arm, whose entries are closed-form). (The paper's n is also
    the number of active joints; here that is ``len(spec.active)``.)
    """

    spec: Any
    q: sp.Matrix
    qd: sp.Matrix
    params: tuple[sp.Symbol, ...]
    B: sp.Matrix
    C: sp.Matrix
    g: sp.Matrix
    bias: sp.Matrix
    defs: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    #: (q̈ symbols, τ(q, q̇, q̈) = B q̈ + n, the intermediates τ needs beyond ``defs``) where the
    #: derivation has a cheaper route to τ than the product (a chain's Newton–Euler); None: the
    #: product is formed
    inverse_dynamics: tuple[sp.Matrix, sp.Matrix, list] | None = None
    #: (τ symbols, q̈(q, q̇, τ) = B⁻¹ (τ − n), its intermediates beyond ``defs``) by a recursive
    #: route (a chain's articulated-body algorithm) beside the LDLᵀ of B; None: no such route
    forward_dynamics: tuple[sp.Matrix, sp.Matrix, list] | None = None

    @property
    def m(self) -> int:
        return self.spec.m

    def p(self, name: str) -> sp.Symbol:
        """Parameter symbol by flattened name, e.g. ``"m_l2"`` or ``"g0"``."""
        return self.params[self.spec.param_names.index(name)]

    def blocks(self, Binv: sp.Matrix) -> dict[str, sp.Matrix]:
        """M0, M1, M2, M3 of B⁻¹ (eqs. 7–8) and M′ (eq. 51) for the spec's active/passive split.

        With the paper's ordering (active joints first) these are the printed blocks; for any other
        split they are the rows/columns of the active (a) and passive (p) joints:
        M0 = B⁻¹[a,a], M1 = B⁻¹[a,p], M2 = B⁻¹[p,a], M3 = B⁻¹[p,p], M′ = B⁻¹[:,a].
        """
        a, p = list(self.spec.active), list(self.spec.passive)
        every = list(range(self.m))
        return {
            "M0": Binv.extract(a, a),
            "M1": Binv.extract(a, p) if p else sp.zeros(len(a), 0),
            "M2": Binv.extract(p, a) if p else sp.zeros(0, len(a)),
            "M3": Binv.extract(p, p) if p else sp.zeros(0, 0),
            "Mprime": Binv.extract(every, a),
        }


@dataclass
class ArmModel(Dynamics):
    """:class:`Dynamics` of a planar :class:`~ftsm_fast.describe.spec.ArmSpec`, with its kinetic and
    potential energy ``T``, ``U`` (the Lagrangian the matrices come from)."""

    T: sp.Expr = sp.Integer(0)
    U: sp.Expr = sp.Integer(0)


def param_symbols(spec: ArmSpec) -> tuple[sp.Symbol, ...]:
    """Positive real SymPy symbols named by the flattened parameter names."""
    return tuple(sp.Symbol(name, positive=True) for name in spec.param_names)


def state_symbols(m: int) -> tuple[sp.Matrix, sp.Matrix]:
    """Joint position and velocity symbols q1..qm, qd1..qdm (real)."""
    q = sp.Matrix([sp.Symbol(f"q{i}", real=True) for i in range(1, m + 1)])
    qd = sp.Matrix([sp.Symbol(f"qd{i}", real=True) for i in range(1, m + 1)])
    return q, qd


def _point_speed_sq(lever: list[sp.Expr], theta_dot: list[sp.Expr], q: sp.Matrix) -> sp.Expr:
    """|ṗ|² of p = Σ_j lever_j u(θ_j):  Σ_jk lever_j lever_k θ̇_j θ̇_k cos(θ_k − θ_j)."""
    total = sp.Integer(0)
    for j in range(len(lever)):
        for k in range(len(lever)):
            rel = sum(q[j + 1 : k + 1], sp.Integer(0)) if k >= j else -sum(q[k + 1 : j + 1])
            total += lever[j] * lever[k] * theta_dot[j] * theta_dot[k] * sp.cos(rel)
    return total


def derive(spec: ArmSpec) -> ArmModel:
    """Derive B, C (Christoffel symbols of the first kind), g and n for ``spec``.

    Link i's centre of mass lies at distance l_i along link i; rotor i sits on joint i's axis,
    carried by link i−1, and spins at ω_{i−1} + k_ri q̇_i (Siciliano eq. 7.22 ff.). Gravity acts
    along −y with the arm in the vertical plane, θ measured from the x axis (the paper's g uses c1).
    """
    m = spec.m
    q, qd = state_symbols(m)
    params = param_symbols(spec)
    par = dict(zip(spec.param_names, params, strict=True))
    a = [par[f"a{i}"] for i in range(1, m + 1)]
    theta = [sum(q[: i + 1], sp.Integer(0)) for i in range(m)]
    theta_dot = [sum(qd[: i + 1], sp.Integer(0)) for i in range(m)]
    g0 = par["g0"]

    T = sp.Integer(0)
    U = sp.Integer(0)
    for i in range(m):
        s = {f: par[f"{f}{i + 1}"] for f in LINK_FIELDS}
        # link i: centre of mass at a_1 u_1 + … + a_{i-1} u_{i-1} + l_i u_i
        lever = a[:i] + [s["l"]]
        T += s["m_l"] / 2 * _point_speed_sq(lever, theta_dot[: i + 1], q)
        T += s["I_l"] / 2 * theta_dot[i] ** 2
        U += s["m_l"] * g0 * sum((lever[j] * sp.sin(theta[j]) for j in range(i + 1)), sp.Integer(0))
        # rotor i: on joint i's axis, at a_1 u_1 + … + a_{i-1} u_{i-1}
        if i > 0:
            T += s["m_m"] / 2 * _point_speed_sq(a[:i], theta_dot[:i], q)
            U += s["m_m"] * g0 * sum((a[j] * sp.sin(theta[j]) for j in range(i)), sp.Integer(0))
        carrier = theta_dot[i - 1] if i > 0 else sp.Integer(0)
        T += s["I_m"] / 2 * (carrier + s["k_r"] * qd[i]) ** 2
    T = sp.expand(T)
    U = sp.expand(U)

    B = sp.Matrix(m, m, lambda i, j: sp.expand(sp.diff(T, qd[i], qd[j])))
    # Christoffel symbols: c_ijk = ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i), C_ij = Σ_k c_ijk q̇_k
    dB = [B.diff(q[k]) for k in range(m)]
    C = sp.zeros(m, m)
    for i in range(m):
        for j in range(m):
            C[i, j] = sp.expand(
                sum(
                    (dB[k][i, j] + dB[j][i, k] - dB[i][j, k]) / 2 * qd[k]
                    for k in range(m)
                )
            )
    g = sp.Matrix([sp.expand(sp.diff(U, q[i])) for i in range(m)])
    bias = (C * qd + g).applyfunc(sp.expand)
    return ArmModel(spec=spec, q=q, qd=qd, params=params, B=B, C=C, g=g, bias=bias, T=T, U=U)
