"""The one expression walker every backend prints through: it fixes the supported node set and the
order of every floating-point operation.

SymPy's ``Add`` and ``Mul`` are n-ary and unordered; a printer that folds them in its own order
(SymPy's string printer sorts terms for display, CasADi folds ``args``) rounds differently, so the
backends would disagree in the last bit and, where a value sits at 0 (``sign(s)`` with
q = q_ref exactly), even in sign. :func:`walk` turns each expression into binary operations in
one deterministic order and hands them to a backend's :class:`Ops`; every backend therefore
executes the same IEEE operations in the same order, and :class:`CountOps` counts exactly what
they execute.

Supported nodes: symbols, numbers, Add, Mul (factors with a negative numeric exponent become one
division), Pow (small integer exponents as multiplications, ½ as sqrt, anything else as pow), sin,
cos, atan, tanh, exp, Abs, sign, Max and Min. Any other node raises :class:`UnsupportedNode`
naming it.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Protocol

import sympy as sp

#: Integer powers up to this exponent are repeated multiplications (x**3 = (x*x)*x).
MAX_INT_POW = 4
#: The operation classes counted by :class:`CountOps` (negations count as additions).
OP_CLASSES = ("add", "mul", "div", "sqrt", "pow", "trig", "exp", "abs_sign")


class UnsupportedNode(TypeError):
    """An expression node no backend can print."""


class Ops(Protocol):
    """What a backend implements: one method per operation of the walker."""

    def symbol(self, sym: sp.Symbol) -> Any: ...
    def number(self, value: float) -> Any: ...
    def add(self, a: Any, b: Any) -> Any: ...
    def sub(self, a: Any, b: Any) -> Any: ...
    def mul(self, a: Any, b: Any) -> Any: ...
    def div(self, a: Any, b: Any) -> Any: ...
    def neg(self, a: Any) -> Any: ...
    def pow(self, a: Any, b: Any) -> Any: ...
    def call(self, fn: str, a: Any) -> Any: ...  # sqrt, sin, cos, atan, tanh, exp, abs, sign
    def max(self, a: Any, b: Any) -> Any: ...
    def min(self, a: Any, b: Any) -> Any: ...


_FUNCTIONS = {sp.sin: "sin", sp.cos: "cos", sp.tanh: "tanh", sp.exp: "exp", sp.Abs: "abs",
              sp.sign: "sign", sp.atan: "atan"}


def _is_reciprocal(f: sp.Expr) -> bool:
    return f.is_Pow and f.exp.is_Number and f.exp < 0


def walk(expr: sp.Expr, ops: Ops, memo: dict) -> Any:
    """Evaluate ``expr`` with ``ops``; ``memo`` maps already-walked subexpressions to results."""
    if expr in memo:
        return memo[expr]
    if expr.is_Symbol:
        out = ops.symbol(expr)
    elif expr.is_Number:
        if not expr.is_finite:
            raise UnsupportedNode(f"non-finite constant {expr}")
        out = ops.number(float(expr))
    elif isinstance(expr, sp.Add):
        terms = expr.args
        out = walk(terms[0], ops, memo)
        for term in terms[1:]:
            coeff, rest = term.as_coeff_Mul()
            if coeff == -1:
                out = ops.sub(out, walk(rest, ops, memo))
            else:
                out = ops.add(out, walk(term, ops, memo))
    elif isinstance(expr, sp.Mul):
        coeff, factors = expr.as_coeff_mul()
        num = [f for f in factors if not _is_reciprocal(f)]
        den = [f.base ** -f.exp for f in factors if _is_reciprocal(f)]
        if num:
            out = walk(num[0], ops, memo)
            for f in num[1:]:
                out = ops.mul(out, walk(f, ops, memo))
        else:
            out = ops.number(float(coeff))
        if num and coeff == -1:
            out = ops.neg(out)
        elif num and coeff != 1:
            out = ops.mul(ops.number(float(coeff)), out)
        if den:
            d = walk(den[0], ops, memo)
            for f in den[1:]:
                d = ops.mul(d, walk(f, ops, memo))
            out = ops.div(out, d)
    elif isinstance(expr, sp.Pow):
        base, ex = expr.base, expr.exp
        if ex.is_Integer and 1 <= abs(int(ex)) <= MAX_INT_POW:
            b = walk(base, ops, memo)
            out = b
            for _ in range(abs(int(ex)) - 1):
                out = ops.mul(out, b)
            if ex < 0:
                out = ops.div(ops.number(1.0), out)
        elif ex == sp.Rational(1, 2):
            out = ops.call("sqrt", walk(base, ops, memo))
        elif ex == sp.Rational(-1, 2):
            out = ops.div(ops.number(1.0), ops.call("sqrt", walk(base, ops, memo)))
        else:
            out = ops.pow(walk(base, ops, memo), walk(ex, ops, memo))
    elif type(expr) in _FUNCTIONS:
        out = ops.call(_FUNCTIONS[type(expr)], walk(expr.args[0], ops, memo))
    elif isinstance(expr, sp.Max | sp.Min):
        fold = ops.max if isinstance(expr, sp.Max) else ops.min
        out = walk(expr.args[0], ops, memo)
        for a in expr.args[1:]:
            out = fold(out, walk(a, ops, memo))
    else:
        raise UnsupportedNode(f"no backend supports {type(expr).__name__}: {expr}")
    memo[expr] = out
    return out


class CountOps:
    """Counts the operations the walker emits (each shared node once)."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def symbol(self, sym):
        return None

    def number(self, value):
        return None

    def _op(self, cls: str, *_):
        self.counts[cls] += 1

    def add(self, a, b):
        self._op("add")

    sub = add

    def neg(self, a):
        self._op("add")

    def mul(self, a, b):
        self._op("mul")

    def div(self, a, b):
        self._op("div")

    def pow(self, a, b):
        self._op("pow")

    def call(self, fn, a):
        self._op({"sqrt": "sqrt", "sin": "trig", "cos": "trig", "atan": "trig", "tanh": "exp",
                  "exp": "exp", "abs": "abs_sign", "sign": "abs_sign"}[fn])

    def max(self, a, b):
        self._op("abs_sign")

    min = max
