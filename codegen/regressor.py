"""The inverse dynamics as a product τ = Y(q, q̇, q̈) π_std: the regressor of a model's standard
parameters, and its base parameters (the identifiable combinations).

Standard parameters (the order of π_std, per joint i, then the next joint):

* Spatial chain (:mod:`codegen.spatial`), Pinocchio's order of ``Inertia.toDynamicParameters``
  then the armature: ``m``, ``mx, my, mz`` (the first moment m·c), ``ixx, ixy, iyy, ixz, iyz,
  izz`` (the inertia about the body frame's origin, I_c + m(|c|² 1 − c cᵀ)), ``ia``; after
  every joint's, ``rc<i>``: the rotor coupling κ of each joint whose description has one
  (:mod:`ftsm_fast.describe.chain`; its column is body i−1's internal angular momentum's).
* Planar arm (:mod:`codegen.model`): link mass ``m`` = m_l, first moment ``mx`` = m_l l, inertia
  about the joint ``j`` = I_l + m_l l², rotor mass ``mm`` = m_m, and the rotor's
  ``im`` = I_m, ``imk`` = k_r I_m, ``imkk`` = k_r² I_m (its kinetic energy
  ½ I_m (ω_{i−1} + k_r q̇_i)² is linear in the three).
* Both: viscous friction ``fv`` (column q̇_i) and Coulomb friction ``fc`` (column
  tanh(q̇_i / v_c), a smooth sign: within 1 % of sign(q̇) beyond |q̇| = 2.65 v_c).

The regressor reads the parameter vector too: the planar arm's geometry (``a``) and every
model's ``g0`` are in it; its inertial entries are not used. The geometry of a chain is folded in
as numbers.

The chain's regressor is Newton–Euler's (Atkeson, An and Hollerbach 1986): each body's wrench is
linear in its ten parameters, and carrying each column of that linear map down the chain gives
the columns of Y. The planar arm's is read off its Lagrangian derivation by collecting the
expanded τ = B q̈ + n by the parameter monomials, so both routes differ from the one the
dynamics kernels take.

Base parameters (Gautier 1990): Y is evaluated at random states and stacked; its columns are
taken in the standard order and a column is kept when it is not (to 1e-8 of its norm) a
combination of those kept before. The kept columns make the base regressor Y_b, and each base
parameter is its standard parameter plus the combination of the dropped ones that regroups
into it: β = π_kept + K π_dropped, Y π = Y_b β for every π. (An ordered QR, not Businger–Golub
pivoting: pivot ties are common, e.g. equal column norms, and a tie broken by rounding would make
the committed manifest differ between machines.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from codegen.emit.cse import Program, optimize
from codegen.emit.walker import walk
from codegen.ir import Intermediates, Kernel, flat, vec
from codegen.model import derive, state_symbols
from codegen.spatial import (
    ASSUMPTIONS,
    body_wrench,
    geometry,
    kinematics,
    rotor_axis,
    to_parent,
)
from ftsm_fast.core.standard import CHAIN_FIELDS, FRICTION_FIELDS, PLANAR_FIELDS, random_states
from ftsm_fast.describe.chain import ChainSpec

#: Relative residual below which a column of the stacked regressor counts as dependent.
RANK_TOL = 1e-8
#: A column whose norm is below this fraction of the largest one's is a zero column.
ZERO_COLUMN = 1e-10
#: Random states stacked for the base parameters (per joint).
STATES_PER_JOINT = 40
#: Digits kept in a regrouping coefficient (the manifest's text is the same on every machine).
DIGITS = 10
#: The name of the Coulomb velocity scale v_c (a scalar input of the regressor kernels).
COULOMB_SCALE = "vc"


@dataclass
class Regressor:
    """Y(q, q̇, q̈) of a model: ``Y`` (m × P_std) in the symbols ``q``, ``qd``, ``qdd``, the
    model's parameter symbols ``params`` (geometry and g0) and ``vc``; ``defs`` the named
    intermediates it refers to; ``names`` and ``kinds`` of the standard parameters."""

    family: str
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    q: sp.Matrix
    qd: sp.Matrix
    qdd: sp.Matrix
    params: tuple[sp.Symbol, ...]
    vc: sp.Symbol
    Y: sp.Matrix
    defs: list[tuple[sp.Symbol, sp.Expr]]


def standard_names(family: str, m: int, coupled: tuple[int, ...] = ()) -> tuple[str, ...]:
    """``m1, mx1, …, fv1, fc1, m2, …`` — the standard parameter vector's names — then ``rc<i>``
    of a chain's ``coupled`` joints (1-based: its rotor couplings)."""
    fields = (CHAIN_FIELDS if family == "chain" else PLANAR_FIELDS) + FRICTION_FIELDS
    return tuple(f"{f}{i}" for i in range(1, m + 1) for f in fields) + tuple(
        f"rc{i}" for i in coupled)


def _kind(field: str) -> str:
    if field in ("m", "mm", "ia", "im", "imkk", "j", "ixx", "iyy", "izz", "fv", "fc"):
        return "nonnegative"
    return "real"


def derive_regressor(spec) -> Regressor:
    """The regressor of ``spec`` (a :class:`~ftsm_fast.describe.chain.ChainSpec` or a planar
    :class:`~ftsm_fast.describe.spec.ArmSpec`)."""
    family = spec.family
    chain = family == "chain"
    m = spec.m
    qdd = sp.Matrix([sp.Symbol(f"qdd{i}", real=True) for i in range(1, m + 1)])
    vc = sp.Symbol(COULOMB_SCALE, positive=True)
    q, qd, params, columns, defs = (_chain_columns if chain else _planar_columns)(spec, qdd)
    fields = (CHAIN_FIELDS if chain else PLANAR_FIELDS) + FRICTION_FIELDS
    coupled = spec.coupled if chain else ()
    Y = sp.zeros(m, m * len(fields) + len(coupled))
    for i in range(m):
        for k, field in enumerate(fields):
            col = i * len(fields) + k
            if field == "fv":
                Y[i, col] = qd[i]
            elif field == "fc":
                Y[i, col] = sp.tanh(qd[i] / vc)
            else:
                for row, value in columns[(i, field)].items():
                    Y[row, col] = value
    for k, i in enumerate(coupled):
        for row, value in columns[(i - 1, "rc")].items():
            Y[row, m * len(fields) + k] = value
    names = standard_names(family, m, coupled)
    kinds = tuple(_kind(n.rstrip("0123456789")) for n in names)
    return Regressor(family, names, kinds, q, qd, qdd, params, vc, Y, defs)


def _chain_columns(spec: ChainSpec, qdd: sp.Matrix):
    """Newton–Euler's columns: body j's wrench per unit of each of its parameters, carried to
    every joint i ≤ j and projected on its axis."""
    m = spec.m
    q, qd = state_symbols(m)
    params = tuple(sp.Symbol(name, **ASSUMPTIONS[kind])
                   for name, kind in zip(spec.param_names, spec.param_kinds, strict=True))
    g0 = params[spec.param_names.index("g0")]
    ch = Intermediates("_y")
    R, p, z, rev = geometry(ch, spec, q)
    motion = kinematics(ch, "y", R, p, z, rev, qd, qdd, g0)
    unit = sp.symbols("u0:10", real=True)  # the ten inertial parameters, in CHAIN_FIELDS order
    mass, h = unit[0], sp.Matrix(unit[1:4])
    xx, xy, yy, xz, yz, zz = unit[4:10]
    Io = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    columns: dict[tuple[int, str], dict[int, sp.Expr]] = {}
    for j, (w, wd, a) in enumerate(motion):
        f, n = body_wrench(w, wd, a, mass, h, Io)
        for k, field in enumerate(CHAIN_FIELDS[:10]):
            fk = sp.Matrix([sp.expand(sp.diff(x, unit[k])) for x in f])
            nk = sp.Matrix([sp.expand(sp.diff(x, unit[k])) for x in n])
            col: dict[int, sp.Expr] = {}
            for i in reversed(range(j + 1)):
                if i < j:
                    fk, nk = to_parent(R[i + 1], p[i + 1], fk, nk)
                fk = sp.Matrix([ch.let(f"f{j}_{k}_{i}_{c}", sp.expand(x))
                                for c, x in enumerate(fk)])
                nk = sp.Matrix([ch.let(f"n{j}_{k}_{i}_{c}", sp.expand(x))
                                for c, x in enumerate(nk)])
                col[i] = sp.expand((z[i].T * (nk if rev[i] else fk))[0])
            columns[(j, field)] = col
        columns[(j, "ia")] = {j: qdd[j]}
    for i in spec.coupled:  # the rotor coupling κ_j (codegen.spatial._rnea): per unit κ_j
        j = i - 1
        a = rotor_axis(spec, j)
        w, wd, _ = motion[j - 1]
        nk = qdd[j] * a + qd[j] * w.cross(a)
        fk = sp.zeros(3, 1)
        col = {j: sp.expand((a.T * wd)[0])}
        for b in reversed(range(j)):
            if b < j - 1:
                fk, nk = to_parent(R[b + 1], p[b + 1], fk, nk)
            nk = sp.Matrix([ch.let(f"nr{j}_{b}_{c}", sp.expand(x)) for c, x in enumerate(nk)])
            col[b] = sp.expand((z[b].T * (nk if rev[b] else fk))[0])
        columns[(j, "rc")] = col
    return q, qd, params, columns, ch.defs


def _planar_columns(spec, qdd: sp.Matrix):
    """The planar arm's τ = B q̈ + n, expanded and collected by the inertial monomials."""
    model = derive(spec)
    m = spec.m
    tau = (model.B * qdd + model.bias).applyfunc(sp.expand)
    monomials: dict[sp.Expr, tuple[int, str]] = {}
    for i in range(m):
        s = {f: model.p(f"{f}{i + 1}") for f in ("m_l", "l", "I_l", "m_m", "I_m", "k_r")}
        monomials.update({s["m_l"]: (i, "m"), s["m_l"] * s["l"]: (i, "mx"),
                          s["m_l"] * s["l"] ** 2: (i, "j*"), s["I_l"]: (i, "j"),
                          s["m_m"]: (i, "mm"), s["I_m"]: (i, "im"),
                          s["I_m"] * s["k_r"]: (i, "imk"), s["I_m"] * s["k_r"] ** 2: (i, "imkk")})
    inertial = [model.p(f"{f}{i + 1}") for i in range(m)
                for f in ("m_l", "l", "I_l", "m_m", "I_m", "k_r")]
    columns: dict[tuple[int, str], dict[int, sp.Expr]] = {
        (i, f): {} for i in range(m) for f in (*PLANAR_FIELDS, "j*")}
    for row in range(m):
        for term in sp.Add.make_args(tau[row]):
            coeff, monomial = term.as_independent(*inertial, as_Add=False)
            if monomial not in monomials:
                raise ValueError(f"planar regressor: τ{row + 1} has a term in {monomial},"
                                 " which is not linear in the standard parameters")
            col = columns[monomials[monomial]]
            col[row] = col.get(row, sp.Integer(0)) + coeff
    for i in range(m):
        # J = I_l + m_l l² enters τ only as that sum: both monomials have one column
        same = {r: sp.expand(columns[(i, "j")].get(r, 0) - columns[(i, "j*")].get(r, 0))
                for r in range(m)}
        if any(v != 0 for v in same.values()):
            raise ValueError(f"planar regressor: I_l{i + 1} and m_l{i + 1} l{i + 1}² enter τ"
                             " differently")
    return model.q, model.qd, model.params, columns, []


# -- kernels -----------------------------------------------------------------------------------
def regressor_kernel(reg: Regressor, columns: list[int] | None = None, *, name: str = "regressor",
                     doc: str | None = None) -> Kernel:
    """``name(q, qd, qdd, params, vc, out)``: Y (or its ``columns``) row-major, m × len."""
    m = len(reg.q)
    q, qd, qdd = vec("q", m), vec("qd", m), vec("qdd", m)
    params = vec("params", len(reg.params))
    vc = sp.Symbol(COULOMB_SCALE, real=True)  # (the backends name a scalar input by its symbol)
    sub = dict(zip([*reg.q, *reg.qd, *reg.qdd, *reg.params, reg.vc],
                   [*q, *qd, *qdd, *params, vc], strict=True))
    chain = Intermediates("_")
    for sym, expr in reg.defs:
        sub[sym] = chain.define(sym, expr.xreplace(sub))
    Y = reg.Y if columns is None else reg.Y.extract(list(range(m)), columns)
    return Kernel(name, doc or "Y(q, q̇, q̈): τ = Y π_std (row-major m × P_std; manifest"
                  " \"regressor\" names the columns).",
                  [("q", q), ("qd", qd), ("qdd", qdd), ("params", params), (COULOMB_SCALE, [vc])],
                  [("out", flat(Y.xreplace(sub)))], chain.defs, scalar_inputs=(COULOMB_SCALE,))


class _NumpyOps:
    """The walker's operations on NumPy arrays: a kernel evaluated at many states at once."""

    def __init__(self, env: dict) -> None:
        self.env = env

    def symbol(self, sym):
        return self.env[sym]

    def number(self, value):
        return value

    add = staticmethod(np.add)
    sub = staticmethod(np.subtract)
    mul = staticmethod(np.multiply)
    div = staticmethod(np.divide)
    neg = staticmethod(np.negative)
    pow = staticmethod(np.power)
    max = staticmethod(np.maximum)
    min = staticmethod(np.minimum)

    def call(self, fn, a):
        return getattr(np, fn)(a)


def evaluate(program: Program, inputs: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Every output of an optimised kernel at N points: ``inputs`` maps each input's name to an
    array of shape (N, len) (a scalar input: shape (N,)); returns arrays of shape (N, len) per
    output."""
    env: dict = {}
    for name, syms in program.kernel.inputs:
        values = np.asarray(inputs[name], dtype=float)
        values = values.reshape(len(values), -1)
        env.update({s: values[:, k] for k, s in enumerate(syms)})
    ops, memo = _NumpyOps(env), {}
    for sym, expr in program.assignments:
        env[sym] = walk(expr, ops, memo)
    n = len(next(iter(inputs.values())))
    return [np.stack([np.broadcast_to(walk(e, ops, memo), (n,)) for e in exprs], axis=1)
            for _, exprs in program.outputs]


# -- base parameters ---------------------------------------------------------------------------
@dataclass
class BaseParameters:
    """The base parameters of a regressor: ``kept`` columns (indices into π_std) and the
    regrouping matrix ``K`` (len(kept) × P_std, identity on the kept columns): β = K π_std."""

    names: tuple[str, ...]
    kept: list[int]
    K: np.ndarray

    def expressions(self, standard: tuple[str, ...]) -> list[str]:
        """Each base parameter as an expression of the standard parameters' names."""
        out = []
        for row in self.K:
            terms = [(standard[c], row[c]) for c in np.flatnonzero(row)]
            text = " + ".join(n if v == 1.0 else f"-{n}" if v == -1.0 else f"{v:.{DIGITS}g}*{n}"
                              for n, v in terms)
            out.append(text.replace("+ -", "- "))
        return out


def base_parameters(reg: Regressor, param_values, fields=None,
                    program: Program | None = None) -> BaseParameters:
    """The base parameters of ``reg`` at the model's geometry ``param_values`` (see the module
    docstring), of the standard parameters whose field (``m``, ``ia``, ``fv``, …) is in
    ``fields`` (default: all; e.g. :data:`CHAIN_FIELDS` without ``ia``: the rigid bodies
    alone). ``program``: the optimised ``regressor`` kernel, if the caller has it."""
    m = len(reg.q)
    count = STATES_PER_JOINT * m
    states = random_states(m, count)
    states["params"] = np.tile(np.asarray(param_values, float), (count, 1))
    states[COULOMB_SCALE] = np.full(count, 0.1)
    (Y,) = evaluate(program or optimize(regressor_kernel(reg)), states)
    W = Y.reshape(count * m, -1)
    names = [n.rstrip("0123456789") for n in reg.names]
    candidates = [c for c, f in enumerate(names) if fields is None or f in fields]
    scale = np.linalg.norm(W, axis=0)
    kept: list[int] = []
    Q = np.zeros((W.shape[0], 0))
    for c in candidates:
        if scale[c] <= ZERO_COLUMN * scale.max():  # rounding noise of a structural zero
            continue
        r = W[:, c] - Q @ (Q.T @ W[:, c])
        r -= Q @ (Q.T @ r)  # twice is enough (Kahan–Parlett)
        if np.linalg.norm(r) > RANK_TOL * scale[c]:
            Q = np.column_stack([Q, r / np.linalg.norm(r)])
            kept.append(c)
    dropped = [c for c in candidates if c not in kept]
    K = np.zeros((len(kept), len(reg.names)))
    K[np.arange(len(kept)), kept] = 1.0
    if dropped:
        coeff, *_ = np.linalg.lstsq(W[:, kept], W[:, dropped], rcond=None)
        coeff = np.array([[float(f"{v:.{DIGITS}g}") for v in row] for row in coeff])
        coeff[np.abs(coeff) < 1e-9] = 0.0
        K[:, dropped] = coeff
    return BaseParameters(tuple(reg.names[c] for c in kept), kept, K)
