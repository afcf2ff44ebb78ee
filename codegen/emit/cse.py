"""The optimisation pass shared by every backend: trigonometric reduction, then CSE.

* Trigonometric reduction: every sin/cos of a sum of joint angles is rewritten with the angle-
  addition identities over one sin/cos pair per joint angle, so a kernel calls libm at most twice
  per joint.
* Common-subexpression elimination over the kernel's definitions and outputs together.
The result, a :class:`Program`, is a topologically ordered list of scalar assignments plus the
output expressions; backends only print it.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import sympy as sp

from codegen.emit.walker import OP_CLASSES, CountOps, walk
from codegen.ir import Kernel


@dataclass
class Program:
    """A kernel after optimisation: ``assignments`` in dependency order, then ``outputs``."""

    kernel: Kernel
    assignments: list[tuple[sp.Symbol, sp.Expr]]
    outputs: list[tuple[str, list[sp.Expr]]]


@dataclass
class Compiled:
    """A kernel as the backends print it, without its SymPy trees: the kernel (the builder's own
    object), its operation counts (:func:`op_counts`) and each backend's part of it (what
    ``<backend>.part`` made of its optimised program, by backend module name). Made where the
    program was optimised, so a build's worker sends back text, not expressions."""

    kernel: Kernel
    ops: dict[str, int]
    parts: dict[str, object]


class _TrigReducer:
    """Rewrites sin/cos(q_i + q_j + …) over per-angle symbols c_i = cos q_i, s_i = sin q_i."""

    def __init__(self) -> None:
        self.defs: dict[sp.Symbol, sp.Expr] = {}
        self.cache: dict[sp.Expr, tuple[sp.Expr, sp.Expr]] = {}

    def _pair(self, arg: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
        """(cos arg, sin arg) for a sum of angle symbols, built left to right."""
        if arg in self.cache:
            return self.cache[arg]
        terms = sorted(sp.Add.make_args(arg), key=sp.default_sort_key)
        if len(terms) == 1 and terms[0].is_Symbol:
            name = str(terms[0])
            c, s = sp.Symbol(f"_c_{name}", real=True), sp.Symbol(f"_s_{name}", real=True)
            self.defs[c], self.defs[s] = sp.cos(terms[0]), sp.sin(terms[0])
        elif len(terms) == 1:  # e.g. −q: even/odd symmetry
            coeff, rest = terms[0].as_coeff_Mul()
            if coeff != -1:
                raise ValueError(f"unsupported angle {arg}")
            c0, s0 = self._pair(rest)
            c, s = c0, -s0
        else:
            head = sp.Add(*terms[:-1])
            c0, s0 = self._pair(head)
            c1, s1 = self._pair(terms[-1])
            key = str(arg).replace(" ", "").replace("+", "p").replace("-", "m")
            c = sp.Symbol(f"_c_{key}", real=True)
            s = sp.Symbol(f"_s_{key}", real=True)
            self.defs[c] = c0 * c1 - s0 * s1
            self.defs[s] = s0 * c1 + c0 * s1
        self.cache[arg] = (c, s)
        return c, s

    def __call__(self, expr: sp.Expr) -> sp.Expr:
        trig = sorted(expr.atoms(sp.sin, sp.cos), key=sp.default_sort_key)
        return expr.xreplace(
            {f: self._pair(f.args[0])[0 if isinstance(f, sp.cos) else 1] for f in trig}
        )


def _toposort(nodes: list[tuple[sp.Symbol, sp.Expr]]) -> list[tuple[sp.Symbol, sp.Expr]]:
    """Dependency order; ties broken by original position, so the result is deterministic."""
    index = {sym: k for k, (sym, _) in enumerate(nodes)}
    deps = {sym: {d for d in expr.free_symbols if d in index} for sym, expr in nodes}
    users: dict[sp.Symbol, list[sp.Symbol]] = {sym: [] for sym, _ in nodes}
    for sym, ds in deps.items():
        for d in ds:
            users[d].append(sym)
    missing = {sym: len(ds) for sym, ds in deps.items()}
    ready = [index[sym] for sym, n in missing.items() if n == 0]
    heapq.heapify(ready)
    out = []
    while ready:
        sym, expr = nodes[heapq.heappop(ready)]
        out.append((sym, expr))
        for user in users[sym]:
            missing[user] -= 1
            if missing[user] == 0:
                heapq.heappush(ready, index[user])
    if len(out) != len(nodes):
        raise RuntimeError("cyclic definitions in kernel")
    return out


def optimize(kernel: Kernel) -> Program:
    """Trigonometric reduction + CSE of one kernel (deterministic)."""
    reduce_trig = _TrigReducer()
    defs = [(sym, reduce_trig(expr)) for sym, expr in kernel.defs]
    outs = [(name, [reduce_trig(e) for e in exprs]) for name, exprs in kernel.outputs]
    trig_defs = list(reduce_trig.defs.items())
    all_defs = trig_defs + defs
    flat = [e for _, e in all_defs] + [e for _, es in outs for e in es]
    repl, reduced = sp.cse(flat, symbols=sp.numbered_symbols("x"), order="canonical")
    nd = len(all_defs)
    named = [(sym, expr) for (sym, _), expr in zip(all_defs, reduced[:nd], strict=True)]
    rest = iter(reduced[nd:])
    outputs = [(name, [next(rest) for _ in es]) for name, es in outs]
    assignments = _toposort(named + list(repl))
    # Drop definitions no output needs (e.g. the q̇-dependent parts of a shared chain).
    needed: set[sp.Symbol] = set()
    for _, es in outputs:
        for e in es:
            needed |= e.free_symbols
    kept = []
    for sym, expr in reversed(assignments):
        if sym in needed:
            kept.append((sym, expr))
            needed |= expr.free_symbols
    return Program(kernel, list(reversed(kept)), outputs)


def op_counts(program: Program) -> dict[str, int]:
    """Floating-point operations the backends execute for a program (the walker's count): add
    (with subtractions and negations), mul, div, sqrt, pow, trig (and atan), exp (and tanh),
    abs/sign/max/min.
    """
    ops, memo = CountOps(), {}
    for _, expr in program.assignments:
        walk(expr, ops, memo)
    for _, es in program.outputs:
        for e in es:
            walk(e, ops, memo)
    return {k: ops.counts.get(k, 0) for k in OP_CLASSES}
