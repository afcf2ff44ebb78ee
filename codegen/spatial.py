"""Dynamics of a spatial serial chain (:class:`~ftsm_fast.describe.chain.ChainSpec`), recursive
on named
intermediates so that expression size grows polynomially with the number of joints.

* B: the composite-rigid-body algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, §6.2)
  in body frames, plus the armature on the diagonal and the rotor couplings
  (:mod:`ftsm_fast.describe.chain`) off it.
* n(q, q̇) = C q̇ + g: recursive Newton–Euler with q̈ = 0 and the base accelerating at +g0 ẑ
  (Luh–Walker–Paul; Siciliano §7.5), g(q) the same pass with q̇ = 0.
* C: Christoffel symbols of B (c_ijk = ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i)), the partial
  derivatives taken by forward-mode differentiation through the intermediates. C is therefore a
  third route (from B, not from Newton–Euler): C q̇ + g = n is a test, not a construction.

Body i's frame is its URDF link frame; its inertial parameters (mass m, centre of mass c, inertia
I_c about c, :mod:`ftsm_fast.describe.chain`) stay symbolic; the geometry is folded in as numbers.
The
recursions use the first moment h = m c and the inertia about the body origin
I_o = I_c + m(|c|² 1 − c cᵀ).
"""

from __future__ import annotations

import sympy as sp

from codegen.ir import Intermediates
from codegen.model import Dynamics, state_symbols
from ftsm_fast.core.parameters import BODY_FIELDS
from ftsm_fast.describe.chain import ChainSpec

ASSUMPTIONS = {"positive": {"positive": True}, "nonnegative": {"nonnegative": True},
               "real": {"real": True}}


def _number(x: float) -> sp.Expr:
    """A build-time constant: exact 0 and ±1 (structural zeros and unit axes fold away)."""
    return sp.Integer(int(x)) if x in (0.0, 1.0, -1.0) else sp.Float(x)


def _vector(chain: Intermediates, name: str, v: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([chain.let(f"{name}{k}", sp.expand(v[k])) for k in range(3)])


def _axis_rotation(axis: sp.Matrix, c: sp.Expr, s: sp.Expr) -> sp.Matrix:
    """Rodrigues' rotation about a unit numeric axis by the angle whose cosine/sine are c, s."""
    x, y, z = axis
    k = sp.Matrix([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return sp.eye(3) + s * k + (1 - c) * k * k


def derive_chain(spec: ChainSpec) -> Dynamics:
    """B (CRBA), n and g (RNEA), C (Christoffel symbols of B) of a serial chain."""
    m = spec.m
    q, qd = state_symbols(m)
    params = tuple(sp.Symbol(name, **ASSUMPTIONS[kind])
                   for name, kind in zip(spec.param_names, spec.param_kinds, strict=True))
    par = dict(zip(spec.param_names, params, strict=True))
    ch = Intermediates("_k")
    R, p, z, rev = geometry(ch, spec, q)
    # per-body parameters: mass, first moment h = m c, inertia about the origin I_o
    mass, h, Io = [], [], []
    for i in range(m):
        b = {f: par[f"{f}{i + 1}"] for f in BODY_FIELDS}
        c = sp.Matrix([b["cx"], b["cy"], b["cz"]])
        Ic = sp.Matrix([[b["ixx"], b["ixy"], b["ixz"]], [b["ixy"], b["iyy"], b["iyz"]],
                        [b["ixz"], b["iyz"], b["izz"]]])
        mass.append(b["m"])
        h.append(_vector(ch, f"h{i}_", b["m"] * c))
        Io.append(_symmetric(ch, f"Io{i}_", Ic + b["m"] * ((c.T * c)[0] * sp.eye(3) - c * c.T)))
    rotors = {i - 1: (par[f"rc{i}"], rotor_axis(spec, i - 1)) for i in spec.coupled}
    B = _crba(ch, spec, R, p, z, rev, mass, h, Io, par, rotors)
    g0 = par["g0"]
    bias = _rnea(ch, "n", R, p, z, rev, mass, h, Io, qd, g0, rotors=rotors)
    g = _rnea(ch, "g", R, p, z, rev, mass, h, Io, sp.zeros(m, 1), g0)
    # τ = B q̈ + n by Newton–Euler with q̈ (O(m) operations, not B's O(m²)), the armature
    # as B's diagonal has it; its intermediates (which read q̈) kept apart from ``defs``
    qdd = sp.Matrix(sp.symbols(f"qdd1:{m + 1}", real=True))
    cht = Intermediates(ch.prefix)
    tau = _rnea(cht, "t", R, p, z, rev, mass, h, Io, qd, g0, qdd, rotors) + sp.Matrix(
        [par[f"ia{i + 1}"] * qdd[i] for i in range(m)])
    C = _christoffel(ch, B, q, qd)
    forward = None
    if not rotors:  # a rotor riding on the previous body couples joints ABA does not model
        u = sp.Matrix(sp.symbols(f"tau1:{m + 1}", real=True))
        cha = Intermediates(ch.prefix)
        forward = (u, _aba(cha, R, p, z, rev, mass, h, Io, [par[f"ia{i + 1}"] for i in range(m)],
                           qd, u, g0), cha.defs)
    return Dynamics(spec=spec, q=q, qd=qd, params=params, B=B, C=C, g=g, bias=bias,
                    defs=ch.defs, inverse_dynamics=(qdd, tau, cht.defs),
                    forward_dynamics=forward)


def rotor_axis(spec: ChainSpec, i: int) -> sp.Matrix:
    """Joint i's (0-based) axis in the previous body's frame (the base's for i = 0): where the
    rotor that body carries spins (the joint's own rotation leaves its axis fixed)."""
    joint = spec.joints[i]
    E = sp.Matrix([[_number(x) for x in row] for row in joint.rotation])
    return (E * sp.Matrix([_number(a) for a in joint.axis])).applyfunc(sp.expand)


def geometry(ch: Intermediates, spec: ChainSpec, q: sp.Matrix):
    """Per joint i: the rotation R_i and translation p_i of body i's frame in its parent's (as
    named intermediates of q), the joint axis z_i and whether the joint is revolute."""
    R, p, z, rev = [], [], [], []
    for i, joint in enumerate(spec.joints):
        E = sp.Matrix([[_number(x) for x in row] for row in joint.rotation])
        axis = sp.Matrix([_number(a) for a in joint.axis])
        r0 = sp.Matrix([_number(t) for t in joint.translation])
        if joint.kind == "revolute":
            Ri, pi = E * _axis_rotation(axis, sp.cos(q[i]), sp.sin(q[i])), r0
        else:
            Ri, pi = E, r0 + E * axis * q[i]
        R.append(ch.matrix(f"R{i}_", Ri.applyfunc(sp.expand)))
        p.append(_vector(ch, f"p{i}_", pi))
        z.append(axis)
        rev.append(joint.kind == "revolute")
    return R, p, z, rev


def _symmetric(ch: Intermediates, name: str, M: sp.Matrix) -> sp.Matrix:
    """A symmetric 3×3 matrix as six named entries."""
    e = {(r, c): ch.let(f"{name}{r}{c}", sp.expand(M[r, c])) for r in range(3)
         for c in range(r, 3)}
    return sp.Matrix(3, 3, lambda r, c: e[(min(r, c), max(r, c))])


def _crba(ch, spec, R, p, z, rev, mass, h, Io, par, rotors=None) -> sp.Matrix:
    """Composite-rigid-body algorithm: composite (mass, first moment, inertia) of every subtree
    at its body origin, then each column's unit-acceleration wrench carried to the base; then
    the rotor couplings ``rotors`` (joint → (κ, its axis a in the previous body's frame)):
    B_jk += κ_j a_j·(body j−1's angular-velocity column k, in its frame), k < j."""
    m = spec.m
    Mc, Hc, Jc = [None] * m, [None] * m, [None] * m
    for i in reversed(range(m)):
        Mc[i], Hc[i], Jc[i] = mass[i], h[i], Io[i]
        if i + 1 < m:
            k = i + 1
            Hr = R[k] * Hc[k]
            pk = p[k]
            moved = (R[k] * Jc[k] * R[k].T + Mc[k] * ((pk.T * pk)[0] * sp.eye(3) - pk * pk.T)
                     + 2 * (pk.T * Hr)[0] * sp.eye(3) - pk * Hr.T - Hr * pk.T)
            Mc[i] = ch.let(f"Mc{i}", mass[i] + Mc[k])
            Hc[i] = _vector(ch, f"Hc{i}_", h[i] + Hr + Mc[k] * pk)
            Jc[i] = _symmetric(ch, f"Jc{i}_", Io[i] + moved)
    B = sp.zeros(m, m)
    for i in range(m):
        if rev[i]:
            f, n = z[i].cross(Hc[i]), Jc[i] * z[i]
        else:
            f, n = Mc[i] * z[i], Hc[i].cross(z[i])
        f, n = _vector(ch, f"cf{i}_{i}_", f), _vector(ch, f"cn{i}_{i}_", n)
        B[i, i] = ch.let(f"B{i}{i}", sp.expand((z[i].T * (n if rev[i] else f))[0]
                                                + par[f"ia{i + 1}"]))
        for j in reversed(range(i)):
            f_j = R[j + 1] * f
            n = _vector(ch, f"cn{i}_{j}_", R[j + 1] * n + p[j + 1].cross(f_j))
            f = _vector(ch, f"cf{i}_{j}_", f_j)
            B[j, i] = B[i, j] = ch.let(f"B{j}{i}", sp.expand((z[j].T * (n if rev[j] else f))[0]))
    memo: dict[tuple[int, int], sp.Matrix] = {}
    for j, (kappa, a) in (rotors or {}).items():
        for k, column in enumerate(_angular_columns(ch, R, z, rev, j - 1, memo)):
            if column is not None:
                B[j, k] = B[k, j] = ch.let(f"Br{k}{j}", sp.expand(
                    B[j, k] + kappa * (a.T * column)[0]))
    return B


def _angular_columns(ch, R, z, rev, body: int, memo: dict) -> list:
    """Body ``body``'s angular velocity per unit q̇_k, k ≤ body, in its own frame (None for a
    prismatic joint): z_k carried up through R_{k+1} … R_body (``memo``: (k, t) → the column
    in body t's frame, each named once)."""
    out = []
    for k in range(body + 1):
        if not rev[k]:
            out.append(None)
            continue
        v = z[k]
        for t in range(k + 1, body + 1):
            if (k, t) not in memo:
                memo[(k, t)] = _vector(ch, f"wc{k}_{t}_", R[t].T * v)
            v = memo[(k, t)]
        out.append(v)
    return out


def kinematics(ch: Intermediates, tag: str, R, p, z, rev, qd, qdd, g0):
    """The forward pass of Newton–Euler: per body its angular velocity ω, angular acceleration
    ω̇ and the linear acceleration a of its origin, in its own frame, for joint velocities
    ``qd`` and accelerations ``qdd`` (None: q̈ = 0) under gravity (−g0 ẑ of the base, as a base
    acceleration +g0 ẑ)."""
    m = len(R)
    w, wd, a = sp.zeros(3, 1), sp.zeros(3, 1), sp.Matrix([0, 0, g0])
    out = []
    for i in range(m):
        Rt = R[i].T
        a_i = Rt * (a + wd.cross(p[i]) + w.cross(w.cross(p[i])))
        w_in = Rt * w
        qdd_i = sp.Integer(0) if qdd is None else qdd[i]
        if rev[i]:
            w_i = w_in + z[i] * qd[i]
            wd_i = Rt * wd + w_in.cross(z[i] * qd[i]) + z[i] * qdd_i
        else:
            w_i, wd_i = w_in, Rt * wd
            a_i = a_i + 2 * w_in.cross(z[i] * qd[i]) + z[i] * qdd_i
        w, wd, a = (_vector(ch, f"{tag}{name}{i}_", v)
                    for name, v in (("w", w_i), ("wd", wd_i), ("a", a_i)))
        out.append((w, wd, a))
    return out


def body_wrench(w, wd, a, mass, h, Io) -> tuple[sp.Matrix, sp.Matrix]:
    """The force and moment (about its origin, in its frame) that accelerate a body of mass
    ``mass``, first moment ``h`` and inertia ``Io`` about its origin: linear in the three."""
    f = mass * a + wd.cross(h) + w.cross(w.cross(h))
    n = Io * wd + w.cross(Io * w) + h.cross(a)
    return f, n


def to_parent(R_k: sp.Matrix, p_k: sp.Matrix, f: sp.Matrix, n: sp.Matrix):
    """A wrench (f, n about body k's origin, in its frame) in the parent's frame and origin."""
    f_parent = R_k * f
    return f_parent, R_k * n + p_k.cross(f_parent)


def _rnea(ch, tag, R, p, z, rev, mass, h, Io, qd, g0, qdd=None, rotors=None) -> sp.Matrix:
    """Recursive Newton–Euler: the joint forces for velocities ``qd`` and accelerations ``qdd``
    (None: q̈ = 0) under gravity (see :func:`kinematics`); the rotors' armature is the
    caller's (it is not a body's). A rotor coupling (``rotors``: joint j → (κ, a), a in body
    j−1's frame) is body j−1's internal angular momentum κ q̇_j a: its rate
    κ (q̈_j a + ω_{j−1} × q̇_j a) is a moment on body j−1, and joint j takes κ a·ω̇_{j−1}."""
    m = len(R)
    motion = kinematics(ch, tag, R, p, z, rev, qd, qdd, g0)
    forces = [body_wrench(w, wd, a, mass[i], h[i], Io[i]) for i, (w, wd, a) in enumerate(motion)]
    extra = [sp.Integer(0)] * m
    for j, (kappa, a) in (rotors or {}).items():
        w, wd, _ = motion[j - 1]
        qdd_j = sp.Integer(0) if qdd is None else qdd[j]
        f, n = forces[j - 1]
        forces[j - 1] = (f, n + kappa * (qdd_j * a + qd[j] * w.cross(a)))
        extra[j] = kappa * (a.T * wd)[0]
    out = [sp.Integer(0)] * m
    F, N = sp.zeros(3, 1), sp.zeros(3, 1)
    for i in reversed(range(m)):
        f, n = forces[i]
        if i + 1 < m:
            Fk, Nk = to_parent(R[i + 1], p[i + 1], F, N)
            N, F = n + Nk, f + Fk
        else:
            N, F = n, f
        F, N = _vector(ch, f"{tag}F{i}_", F), _vector(ch, f"{tag}N{i}_", N)
        out[i] = ch.let(f"{tag}{i}", sp.expand((z[i].T * (N if rev[i] else F))[0] + extra[i]))
    return sp.Matrix(out)


def _skew(v: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _aba(ch, R, p, z, rev, mass, h, Io, armature, qd, tau, g0) -> sp.Matrix:
    """Articulated-body algorithm: q̈ for joint forces ``tau`` (m×1) at velocities ``qd``.

    Spatial quantities in body i's frame at its origin, as 3-vector pairs: motion (ω, v),
    force (n, f), and an articulated inertia as blocks [[Ī, H], [Hᵀ, M]] acting on (ω̇, a)
    (a rigid body's: Ī = I_o, H = [h]×, M = m 1). Gravity is the base's acceleration +g0 ẑ (as
    in :func:`kinematics`); the armature adds to each joint's D = Sᵀ I^A S (Pinocchio's
    convention, and B's diagonal here). Passes: velocities and bias forces outward, the
    articulated inertias inward (each projected past its joint and carried to the parent:
    rotated, then its origin shifted by p), the accelerations outward.
    """
    m = len(R)
    w, v = sp.zeros(3, 1), sp.zeros(3, 1)
    c, bias, inertia = [], [], []
    for i in range(m):
        Rt, zq = R[i].T, z[i] * qd[i]
        w_i, v_i = Rt * w, Rt * (v + w.cross(p[i]))
        if rev[i]:
            w_i = w_i + zq
        else:
            v_i = v_i + zq
        w, v = _vector(ch, f"aw{i}_", w_i), _vector(ch, f"av{i}_", v_i)
        # c = V × S q̇ (the joint's own S q̇ × S q̇ vanishes)
        c.append((w.cross(zq), v.cross(zq)) if rev[i] else (sp.zeros(3, 1), w.cross(zq)))
        Lw = _vector(ch, f"aLw{i}_", Io[i] * w + h[i].cross(v))
        Lv = _vector(ch, f"aLv{i}_", mass[i] * v - h[i].cross(w))
        bias.append((w.cross(Lw) + v.cross(Lv), w.cross(Lv)))
        inertia.append((Io[i], _skew(h[i]), mass[i] * sp.eye(3)))
    U, D, ud = [None] * m, [None] * m, [None] * m
    for i in reversed(range(m)):
        Ib, H, M = inertia[i]
        n, f = (_vector(ch, f"apn{i}_", bias[i][0]), _vector(ch, f"apf{i}_", bias[i][1]))
        Ib, M = _symmetric(ch, f"aI{i}_", Ib), _symmetric(ch, f"aM{i}_", M)
        H = ch.matrix(f"aH{i}_", H.applyfunc(sp.expand))
        if rev[i]:
            U1, U2 = Ib * z[i], H.T * z[i]
            Dz, uz = (z[i].T * U1)[0], (z[i].T * n)[0]
        else:
            U1, U2 = H * z[i], M * z[i]
            Dz, uz = (z[i].T * U2)[0], (z[i].T * f)[0]
        U1, U2 = _vector(ch, f"aU{i}_", U1), _vector(ch, f"aV{i}_", U2)
        D[i] = ch.let(f"aD{i}", sp.expand(Dz + armature[i]))
        ud[i] = ch.let(f"aud{i}", (tau[i] - uz) / D[i])
        U[i] = (U1, U2)
        if i == 0:
            continue
        Dinv = ch.let(f"aDi{i}", 1 / D[i])
        Ia = _symmetric(ch, f"aIa{i}_", Ib - U1 * U1.T * Dinv)
        Ha = ch.matrix(f"aHa{i}_", (H - U1 * U2.T * Dinv).applyfunc(sp.expand))
        Ma = _symmetric(ch, f"aMa{i}_", M - U2 * U2.T * Dinv)
        c1, c2 = c[i]
        na = n + Ia * c1 + Ha * c2 + U1 * ud[i]
        fa = f + Ha.T * c1 + Ma * c2 + U2 * ud[i]
        # to the parent: rotate into its axes, then move the origin from p to its own
        Rk, S = R[i], _skew(p[i])
        Ir = _symmetric(ch, f"aIr{i}_", Rk * Ia * Rk.T)
        Hr = ch.matrix(f"aHr{i}_", (Rk * Ha * Rk.T).applyfunc(sp.expand))
        Mr = _symmetric(ch, f"aMr{i}_", Rk * Ma * Rk.T)
        HS = ch.matrix(f"aHS{i}_", (Hr * S).applyfunc(sp.expand))
        f_r = _vector(ch, f"afr{i}_", Rk * fa)
        n_o = Rk * na + p[i].cross(f_r)
        Ib_p, H_p, M_p = inertia[i - 1]
        inertia[i - 1] = (Ib_p + Ir - HS - HS.T - S * Mr * S, H_p + Hr + S * Mr, M_p + Mr)
        bias[i - 1] = (bias[i - 1][0] + n_o, bias[i - 1][1] + f_r)
    qdd = [None] * m
    wd, a = sp.zeros(3, 1), sp.Matrix([0, 0, g0])
    for i in range(m):
        Rt = R[i].T
        wd_i, a_i = Rt * wd + c[i][0], Rt * (a + wd.cross(p[i])) + c[i][1]
        U1, U2 = U[i]
        qdd[i] = ch.let(f"aqdd{i}", sp.expand(ud[i] - ((U1.T * wd_i)[0] + (U2.T * a_i)[0])
                                              / D[i]))
        if rev[i]:
            wd_i = wd_i + z[i] * qdd[i]
        else:
            a_i = a_i + z[i] * qdd[i]
        wd, a = _vector(ch, f"awd{i}_", wd_i), _vector(ch, f"aa{i}_", a_i)
    return sp.Matrix(qdd)


def needed_defs(defs: list[tuple[sp.Symbol, sp.Expr]], exprs) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The definitions ``exprs`` depend on, directly or through other definitions, in order."""
    need: set[sp.Symbol] = set()
    for e in exprs:
        need |= sp.sympify(e).free_symbols
    kept = []
    for sym, expr in reversed(defs):
        if sym in need:
            kept.append((sym, expr))
            need |= expr.free_symbols
    return kept[::-1]


def _christoffel(ch: Intermediates, B: sp.Matrix, q: sp.Matrix, qd: sp.Matrix) -> sp.Matrix:
    """C_ij = Σ_k c_ijk q̇_k with ∂B/∂q_k by forward-mode differentiation of the intermediates."""
    m = B.rows
    b_defs = needed_defs(ch.defs, list(B))  # only what B depends on is differentiated
    dB = []
    for k in range(m):
        tangent: dict[sp.Symbol, sp.Expr] = {q[k]: sp.Integer(1)}
        for sym, expr in b_defs:
            if not any(s in tangent for s in expr.free_symbols):
                continue
            d = sum((sp.diff(expr, s) * tangent[s] for s in expr.free_symbols if s in tangent),
                    sp.Integer(0))
            d = sp.expand(d)
            if d != 0:
                tangent[sym] = ch.let(f"d{k}{sym}", d)
        dB.append(sp.Matrix([[tangent.get(b, sp.Integer(0)) if b.is_Symbol else sp.diff(b, q[k])
                              for b in B.row(i)] for i in range(m)]))
    C = sp.zeros(m, m)
    for i in range(m):
        for j in range(m):
            C[i, j] = ch.let(f"C{i}{j}", sp.expand(sum(
                ((dB[k][i, j] + dB[j][i, k] - dB[i][j, k]) / 2 * qd[k] for k in range(m)),
                sp.Integer(0))))
    return C
