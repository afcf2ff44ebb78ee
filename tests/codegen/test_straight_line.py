"""The straight-line compiler (``codegen.emit.straight_line``) computes what Python computes.

Every operation of the body language is compiled to LLVM IR by our own emitter, not by Numba's
frontend; the reference here is CPython evaluating the same text on NumPy float64 scalars
(IEEE-754 division by zero, NaN for a negative base to a fractional power, Python's floored
modulo), so each value must agree bit for bit and each fault code must be the first failed check.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from codegen.emit.straight_line import BodyError, straight_line

BODY = """\
a = x[0]
b = x[1]
c = x[2]
_fault_unless(math.isfinite(a*0.0 + b*0.0 + c*0.0), 1)
s = a + b - c*2.0 / b
p = abs(a) ** c + (-b) ** 0.5
m = (a % b) + (c % 2.0) + (-a % 3.0)
f = math.sin(a)*math.cos(b) + math.tan(c) + math.tanh(a) + math.exp(-abs(b)) + math.sqrt(abs(c))
g = math.log(abs(a) + 1.0) + max(a, b) - min(b, c) + _sign(a) + _sign(-0.0*c)
_ok = (a > -50.0) & (b >= -40.0) & (c < 50.0) & (a <= 60.0) & (b != 7.0) & (not (c == 9.0))
_fault_unless(_ok, 5)
odd = (abs(c) % 1.0 == 0.0) & (c % 2.0 == 1.0)
_fault_unless(not odd, 7)
out[0] = s
out[1] = p
out[2] = m
out[3] = f
out[4] = g
out[5] = c + t
"""

_body = straight_line("probe", ("t", "x", "out"), BODY)


@njit("int64(float64, float64[::1], float64[::1])", cache=False, error_model="numpy",
      _nrt=False)
def probe(t, x, out):
    return _body((t, x, out))


class _Fault(Exception):
    pass


def _fault_unless(cond, code):
    if not cond:
        raise _Fault(code)


def _sign(v):
    return np.float64(1.0) if v > 0 else (np.float64(-1.0) if v < 0 else v)


def _pow_half(v):
    """v ** 0.5 as the compiled body computes it: LLVM folds llvm.pow(v, 0.5) into the correctly
    rounded sqrt (+0 at ±0, +inf at −inf), where CPython's ``**`` calls libm's pow, which is 1
    ulp off for about 0.1 % of arguments (8.951140028311698: ...1085 against sqrt's ...108)."""
    v = np.float64(v)
    if v == 0.0 or np.isinf(v):
        return np.float64(0.0) if v == 0.0 else np.float64(np.inf)
    return np.sqrt(v)


def reference(t: float, x) -> tuple[int, np.ndarray | None]:
    """CPython on the same text: (fault code, outputs or None); ``** 0.5`` as
    :func:`_pow_half`."""
    out = np.zeros(6)
    scope = {"math": math, "_fault_unless": _fault_unless, "_sign": _sign,
             "_pow_half": _pow_half,
             "x": [np.float64(v) for v in x], "out": out, "t": np.float64(t)}
    with np.errstate(all="ignore"):
        try:
            exec(BODY.replace("(-b) ** 0.5", "_pow_half(-b)"), scope)
        except _Fault as fault:
            return fault.args[0], None
    return 0, out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-for-bit equal, NaN equal to NaN."""
    return bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


@pytest.mark.parametrize("x", [[1.5, 2.0, 3.0], [-3.0, 0.7, -2.5], [-60.0, 1.0, 0.0],
                               [2.0, 7.0, 1.0], [np.nan, 1.0, 1.0], [1.0, np.inf, 1.0],
                               [-0.0, 2.0, 5.0], [-3.5, -4.0, 9.0], [4.0, 0.0, 3.0],
                               [0.0, -0.5, -7.0]])
def test_every_operation_matches_python_on_chosen_values(x):
    out = np.full(6, -1.0)
    code = probe(0.25, np.array(x, dtype=float), out)
    want_code, want = reference(0.25, x)
    assert code == want_code
    if want is None:
        assert np.all(out == -1.0), "a failed check must leave the outputs untouched"
    else:
        assert _same(out, want), (out, want)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-80.0, 80.0) | st.sampled_from([0.0, -0.0, 1.0, 2.0, 3.0, -1.0]),
                min_size=3, max_size=3))
def test_every_operation_matches_python_on_random_values(x):
    out = np.full(6, -1.0)
    code = probe(1.0, np.array(x, dtype=float), out)
    want_code, want = reference(1.0, x)
    assert code == want_code
    if want is not None:
        assert _same(out, want), (x, out, want)


@pytest.mark.parametrize("body, what", [
    ("y = x[i]\n", r"only array\[integer literal\]"),
    ("y = foo(1.0)\n", "unknown call"),
    ("y = z + 1.0\n", "used before it is assigned"),
    ("y = x\n", "used as a value"),
    ("for i in range(3):\n    pass\n", "not a body statement"),
    ("y = 1.0 if x[0] else 2.0\n", "not in the straight-line language"),
])
def test_a_body_outside_the_language_is_refused_when_compiled(body, what):
    bad = straight_line("bad", ("x",), body)

    def call(x):
        return bad((x,))

    with pytest.raises(BodyError, match=what):  # when the kernel is compiled
        njit("int64(float64[::1])", cache=False)(call)


def test_body_error_is_a_value_error():
    assert issubclass(BodyError, ValueError)


def test_every_generated_kernels_file_carries_the_compiler_verbatim():
    from pathlib import Path

    from codegen.emit.numba_backend import _straight_line_source
    from ftsm_fast.core.manifest import builtin_models, model_folder

    text = _straight_line_source()
    for name in builtin_models():
        assert text in (Path(model_folder(name)[0]) / "kernels.py").read_text(), name
