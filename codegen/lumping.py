"""Lumped parameters: every kernel split at build time into a parameter-only part and the rest.

The planar arm's B, C, g and n are sums of products (parameter monomial) × (function of the
state): B₁₁ = π₁ + π₂ cos q₂ + π₃ cos q₃ + π₄ cos(q₂ + q₃) with each πₖ a sum of products of
masses, lengths and inertias. A kernel that takes the raw parameter vector recomputes every πₖ on
every call. :class:`Lumper` collects each expression by its state-dependent factors and replaces
every maximal parameter-only subexpression (a bare parameter included) by one entry of a lumped
vector, shared by all kernels of the model (the same expression is one entry; 2X and X are two,
so the hot kernels do not multiply by the factor). The build then emits, for every kernel ``K``
that reads ``params``, a twin ``K_lumped`` that reads ``lumped`` in its place (same position, same
outputs, same guard but for the checks on raw parameters), and one kernel ``lumped(params, out)``
that computes the vector; the raw kernels are unchanged. The known/unknown split of eqs. 3–5 is
unaffected: a plant and a controller with different parameters each lump their own vector.

Collection is by the terms of each sum, so it finds everything for the planar family, whose
entries arrive expanded. A spatial chain's recursions (:mod:`codegen.spatial`) interleave the
state and the inertias at every level; there only the parameter-only subtrees move (the body
inertias and their products), a few percent of the operations.
"""

from __future__ import annotations

import sympy as sp

from codegen.ir import Guard, Kernel

#: Suffix of a kernel's twin that reads the lumped vector.
SUFFIX = "_lumped"
#: The kernel computing the lumped vector from the raw parameters.
LUMP_KERNEL = "lumped"
#: The name of the lumped vector's argument in every twin.
LUMP_INPUT = "lumped"


class Lumper:
    """The lumped vector of one model: ``lumped_k`` → its expression in the raw parameters."""

    def __init__(self, params: list[sp.Symbol]) -> None:
        self.params = list(params)
        self._param_set = frozenset(params)
        self._index: dict[sp.Expr, sp.Symbol] = {}
        self.entries: list[tuple[sp.Symbol, sp.Expr]] = []

    def symbol(self, expr: sp.Expr) -> sp.Expr:
        """The lumped entry holding the parameter-only ``expr`` (a number stays a number)."""
        if expr.is_Number:
            return expr
        sym = self._index.get(expr)
        if sym is None:
            sym = sp.Symbol(f"lumped_{len(self.entries)}", real=True)
            self._index[expr] = sym
            self.entries.append((sym, expr))
        return sym

    def split(self, expr: sp.Expr) -> sp.Expr:
        """``expr`` with each maximal parameter-only part replaced by a lumped entry; a sum's
        terms are first grouped by their state-dependent factor (Σ πₖ · Yₖ(state))."""
        free = expr.free_symbols
        if not free & self._param_set:
            return expr
        if free <= self._param_set:
            return self.symbol(expr)
        state = tuple(sorted(free - self._param_set, key=sp.default_sort_key))
        if expr.is_Add:
            groups: dict[sp.Expr, list[sp.Expr]] = {}
            for term in expr.args:
                coeff, rest = term.as_independent(*state, as_Add=False)
                groups.setdefault(rest, []).append(coeff)
            return sp.Add(*[self.symbol(sp.Add(*coeffs)) * self._split_factor(rest)
                            for rest, coeffs in groups.items()])
        if expr.is_Mul:
            coeff, rest = expr.as_independent(*state, as_Add=False)
            return self.symbol(coeff) * self._split_factor(rest)
        return expr.func(*[self.split(a) for a in expr.args])

    def _split_factor(self, rest: sp.Expr) -> sp.Expr:
        if rest.is_Mul:
            return sp.Mul(*[self.split(f) for f in rest.args])
        return self.split(rest)

    def twin(self, kernel: Kernel) -> Kernel:
        """``kernel`` reading the lumped vector instead of ``params`` (see module docstring)."""
        defs = [(sym, self.split(expr)) for sym, expr in kernel.defs]
        outputs = [(name, [self.split(e) for e in exprs]) for name, exprs in kernel.outputs]
        # (the lumped symbols are filled in by :func:`lump` once every twin is split: the
        # vector grows while later kernels are split, and every twin takes the whole vector)
        inputs = [(LUMP_INPUT, []) if name == "params" else (name, syms)
                  for name, syms in kernel.inputs]
        guard = None
        if kernel.guard is not None:
            g = kernel.guard
            keep = tuple(c for c in g.checks
                         if not (c.value.free_symbols | (c.bound.free_symbols if c.bound is not None
                                                         else set())) & self._param_set)
            guard = Guard(tuple(LUMP_INPUT if n == "params" else n for n in g.finite_inputs),
                          g.rcond_output, g.safe, g.fault_output, keep)
        doc = f"{kernel.doc} Lumped: reads the vector of `lumped(params)` instead of params."
        return Kernel(kernel.name + SUFFIX, doc, inputs, outputs, defs, guard,
                      kernel.scalar_inputs, kernel.formulation)

    def kernel(self) -> Kernel:
        """``lumped(params, out)``: the lumped vector of a parameter vector."""
        return Kernel(LUMP_KERNEL, "The lumped parameter vector (the parameter-only part of"
                      " every kernel; manifest \"lumped\" lists each entry).",
                      [("params", self.params)], [("out", [e for _, e in self.entries])])


def lump(kernels: list[Kernel], params: list[sp.Symbol]) -> list[Kernel]:
    """The lumped vector's kernel and the twin of every kernel that reads ``params``."""
    lumper = Lumper(params)
    twins = [lumper.twin(k) for k in kernels if any(name == "params" for name, _ in k.inputs)]
    symbols = [sym for sym, _ in lumper.entries]
    for t in twins:
        t.inputs = [(name, symbols if name == LUMP_INPUT else syms) for name, syms in t.inputs]
    return [lumper.kernel(), *twins]
