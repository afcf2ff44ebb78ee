"""The kernel IR: backend-neutral kernels (symbolic definitions + outputs) and the linear algebra
written on named intermediates. Imports nothing of the generator; the builder
(:mod:`codegen.kernels`), lumping (:mod:`codegen.lumping`), the spatial derivation and every
backend read it.

A :class:`Kernel` lists its array arguments (inputs as flat symbol lists, outputs as flat
expression lists) and a chain of named intermediate definitions. Linear algebra is done on such
intermediates (an LDLᵀ factorisation of B, never a symbolic inverse of the trigonometric entries),
so expression size grows polynomially with m instead of exploding.

Step kernels additionally carry a :class:`Guard`: which inputs must be finite, which output is the
conditioning measure of M0 and which safe values replace the outputs on a fault. Each backend
implements the guard in its own idiom (branches in Numba, ``if_else`` in CasADi).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

#: A fault is raised when min pivot / max diagonal of S = M0⁻¹ (an upper bound on 1/cond(S))
#: falls below RCOND_MIN, i.e. when cond(M0) > 1e12 for certain.
RCOND_MIN = 1e-12


@dataclass(frozen=True)
class Check:
    """One admissible-value condition on a step's inputs: ``value`` ``op`` ``bound`` for op in
    gt, ge, lt, le; ``integer`` (value is a whole number) and ``odd`` (an odd whole number)."""

    op: str
    value: sp.Expr
    bound: sp.Expr | None = None


@dataclass
class Guard:
    """Fault handling of a step kernel (see module docstring)."""

    finite_inputs: tuple[str, ...]
    rcond_output: str
    safe: dict[str, tuple[str, ...] | float]  # output → input name to hold, or a constant
    fault_output: str = "fault"
    checks: tuple[Check, ...] = ()  # after the finite check: fault 5 unless all hold


@dataclass
class Kernel:
    """Backend-neutral kernel: ``name(inputs..., outputs...)`` writing into the outputs."""

    name: str
    doc: str
    inputs: list[tuple[str, list[sp.Symbol]]]
    outputs: list[tuple[str, list[sp.Expr]]]
    defs: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    guard: Guard | None = None
    scalar_inputs: tuple[str, ...] = ()
    #: how the outputs are computed where a kernel has several routes (e.g. "ldl", "aba");
    #: the build keeps the cheapest of the kernels of one name (:mod:`codegen.formulations`)
    formulation: str = ""


class Intermediates:
    """Named intermediate definitions with deterministic names."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.defs: list[tuple[sp.Symbol, sp.Expr]] = []

    def let(self, name: str, expr: sp.Expr) -> sp.Expr:
        if expr.is_Atom:
            return expr
        sym = sp.Symbol(f"{self.prefix}{name}", real=True)
        self.defs.append((sym, expr))
        return sym

    def matrix(self, name: str, M: sp.Matrix) -> sp.Matrix:
        return sp.Matrix(M.rows, M.cols, lambda i, j: self.let(f"{name}{i}{j}", M[i, j]))

    def define(self, sym: sp.Symbol, expr: sp.Expr) -> sp.Expr:
        """Like :meth:`let` for an already named intermediate (a model's own definitions)."""
        if expr.is_Atom:
            return expr
        self.defs.append((sym, expr))
        return sym

    def vector(self, name: str, entries) -> sp.Matrix:
        """A column of named intermediates ``<name>0, <name>1, …``."""
        return sp.Matrix([self.let(f"{name}{i}", x) for i, x in enumerate(entries)])


def ldl(chain: Intermediates, A: sp.Matrix, tag: str) -> tuple[list[list[sp.Expr]], list[sp.Expr]]:
    """LDLᵀ of symmetric positive definite A (no square roots): L unit lower, D diagonal."""
    n = A.rows
    L = [[sp.Integer(0)] * n for _ in range(n)]
    D = [sp.Integer(0)] * n
    for j in range(n):
        L[j][j] = sp.Integer(1)
        D[j] = chain.let(f"{tag}D{j}", A[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)),
                                                      sp.Integer(0)))
        for i in range(j + 1, n):
            acc = A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), sp.Integer(0))
            L[i][j] = chain.let(f"{tag}L{i}{j}", acc / D[j])
    return L, D


def ldl_solve(chain: Intermediates, L, D, rhs: sp.Matrix, tag: str) -> sp.Matrix:
    """Solve L D Lᵀ x = rhs by forward and back substitution."""
    n = len(D)
    y = [sp.Integer(0)] * n
    for i in range(n):
        y[i] = chain.let(f"{tag}y{i}", rhs[i] - sum((L[i][k] * y[k] for k in range(i)),
                                                    sp.Integer(0)))
    x = [sp.Integer(0)] * n
    for i in reversed(range(n)):
        x[i] = chain.let(f"{tag}x{i}", y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)),
                                                         sp.Integer(0)))
    return sp.Matrix(x)


def ldl_inverse(chain: Intermediates, L, D, tag: str) -> sp.Matrix:
    """A⁻¹ column by column from the factorisation (symmetric: only the lower half is formed)."""
    n = len(D)
    cols = [ldl_solve(chain, L, D, sp.eye(n)[:, j], f"{tag}{j}") for j in range(n)]
    return sp.Matrix(n, n, lambda i, j: cols[j][i] if i >= j else cols[i][j])


def vec(name: str, n: int) -> list[sp.Symbol]:
    """Flat symbol list ``name_0 … name_{n−1}`` for an array argument."""
    return [sp.Symbol(f"{name}_{i}", real=True) for i in range(n)]


def flat(M: sp.Matrix) -> list[sp.Expr]:
    """Row-major entries of a matrix (the layout of every matrix output)."""
    return [M[i, j] for i in range(M.rows) for j in range(M.cols)]


def arguments(kernel: Kernel) -> list[tuple[str, int, str]]:
    """The kernel's arguments in call order: (name, length, kind) with kind "scalar", "in",
    "out" or "fault". This is the signature every backend and the manifest publish."""
    args = [(name, len(syms), "scalar" if name in kernel.scalar_inputs else "in")
            for name, syms in kernel.inputs]
    args += [(name, len(exprs), "out") for name, exprs in kernel.outputs
             if not (kernel.guard and name == kernel.guard.rcond_output)]
    if kernel.guard:
        args.append((kernel.guard.fault_output, 1, "fault"))
    return args
