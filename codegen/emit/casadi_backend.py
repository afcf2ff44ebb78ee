"""CasADi backend: optimised programs → ``casadi.Function`` (saved ``.casadi``) and C sources.

The SX graph is built from the same optimised :class:`~codegen.emit.cse.Program` the Numba
backend prints, through the same walker and with CasADi's on-the-fly rewriting off, so both
targets evaluate one expression DAG with the same IEEE operations. Guards use ``if_else``, which
CasADi emits as a C conditional, so a NaN on the unselected branch never leaks into an output.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import casadi as ca
import sympy as sp

from codegen.controllers import (
    FAULT_BAD_VALUE,
    FAULT_ILL_CONDITIONED,
    FAULT_NONFINITE_INPUT,
    FAULT_NONFINITE_OUTPUT,
)
from codegen.emit.cse import Compiled, Program
from codegen.emit.walker import walk
from codegen.ir import RCOND_MIN, arguments


class CasadiOps:
    """The walker's operations as CasADi SX (so the SX graph has the walker's operation order)."""

    _CALLS = {"sqrt": ca.sqrt, "sin": ca.sin, "cos": ca.cos, "atan": ca.atan, "tanh": ca.tanh,
              "exp": ca.exp, "abs": ca.fabs, "sign": ca.sign}

    def __init__(self, env: dict[sp.Symbol, ca.SX]) -> None:
        self.env = env

    def symbol(self, sym):
        return self.env[sym]

    def number(self, value):
        return ca.SX(value)

    def add(self, a, b):
        return a + b

    def sub(self, a, b):
        return a - b

    def mul(self, a, b):
        return a * b

    def div(self, a, b):
        return a / b

    def neg(self, a):
        return -a

    def pow(self, a, b):
        return ca.power(a, b)

    def call(self, fn, a):
        return self._CALLS[fn](a)

    def max(self, a, b):
        return ca.fmax(a, b)

    def min(self, a, b):
        return ca.fmin(a, b)


def _check(check, ops: CasadiOps, memo: dict) -> ca.SX:
    """One admissible-value condition (see :class:`codegen.ir.Check`) as SX, 1 where true."""
    v = walk(check.value, ops, memo)
    if check.op == "integer":
        return ca.fmod(ca.fabs(v), 1.0) == 0
    if check.op == "odd":
        return ca.fmod(v, 2.0) == 1
    b = walk(check.bound, ops, memo)
    return {"gt": v > b, "ge": v >= b, "lt": v < b, "le": v <= b}[check.op]


def _all_true(conditions: list) -> ca.SX:
    """The conjunction of ``conditions`` as a balanced tree: a dependency chain of log2(n)
    operations, not n (the checks run on every sample)."""
    level = list(conditions) or [ca.SX(1)]
    while len(level) > 1:
        level = [ca.logic_and(level[i], level[i + 1]) if i + 1 < len(level) else level[i]
                 for i in range(0, len(level), 2)]
    return level[0]


def _all_finite(x: ca.SX) -> ca.SX:
    """1 where every entry is finite (|x| < inf is false for inf and NaN)."""
    return _all_true([ca.fabs(x[i]) < ca.inf for i in range(x.numel())])


@contextmanager
def exact_operations():
    """CasADi rewrites expressions as they are built (x·(1/y) → x/y, (x·y)/y → x), which rounds
    differently from the walker's operations; building with that off keeps every backend on the
    same IEEE operations, so Numba, CasADi and the C code agree to the bit."""
    before = ca.GlobalOptions.getSimplificationOnTheFly()
    ca.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        yield
    finally:
        ca.GlobalOptions.setSimplificationOnTheFly(before)


def to_function(program: Program, model: str) -> ca.Function:
    """A named-input/named-output ``casadi.Function`` ``<model>_<kernel>`` for one program."""
    with exact_operations():
        return _to_function(program, model)


def _to_function(program: Program, model: str) -> ca.Function:
    k = program.kernel
    env: dict[sp.Symbol, ca.SX] = {}
    args = []
    for name, syms in k.inputs:
        x = ca.SX.sym(name, len(syms))
        args.append(x)
        for i, s in enumerate(syms):
            env[s] = x[i]
    memo: dict = {}
    ops = CasadiOps(env)
    for sym, expr in program.assignments:
        env[sym] = walk(expr, ops, memo)
    outs = {name: ca.vertcat(*[walk(e, ops, memo) for e in exprs])
            for name, exprs in program.outputs}
    if k.guard:
        g = k.guard
        arg = dict(zip([n for n, _ in k.inputs], args, strict=True))
        ok_in = _all_finite(ca.vertcat(*[arg[n] for n in g.finite_inputs]))
        ok_values = _all_true([_check(check, ops, memo) for check in g.checks])
        ok_cond = outs.pop(g.rcond_output) > RCOND_MIN
        ok_out = _all_finite(ca.vertcat(*outs.values()))
        fault = ca.if_else(
            ca.logic_not(ok_in), FAULT_NONFINITE_INPUT,
            ca.if_else(ca.logic_not(ok_values), FAULT_BAD_VALUE,
                       ca.if_else(ca.logic_not(ok_cond), FAULT_ILL_CONDITIONED,
                                  ca.if_else(ca.logic_not(ok_out), FAULT_NONFINITE_OUTPUT, 0))))
        good = fault == 0
        for name, rule in g.safe.items():
            if isinstance(rule, tuple):
                src = arg[rule[0]]
                safe = ca.vertcat(*[ca.if_else(ca.fabs(src[i]) < ca.inf, src[i], 0)
                                    for i in range(src.numel())])
            else:
                safe = ca.SX.zeros(outs[name].numel()) + rule
            outs[name] = ca.vertcat(*[ca.if_else(good, outs[name][i], safe[i])
                                      for i in range(outs[name].numel())])
        outs[g.fault_output] = fault
    return ca.Function(f"{model}_{k.name}", args, list(outs.values()), [n for n, _ in k.inputs],
                       list(outs))


def _c_array(values) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def model_header(compiled: list[Compiled], spec) -> str:
    """``c/<model>_model.h``: everything a C caller needs besides the functions: sizes, the
    default parameter vector, the index of every parameter, each controller's gain order and
    default gains, its state and diagnostics layout, and the fault codes."""
    from codegen.controllers import BY_NAME, FAULTS

    up = spec.name.upper()
    m, n = spec.m, len(spec.active)
    lines = [f"/* Sizes, parameters, gains and fault codes of model {spec.name}. Generated by"
             " `python -m codegen build`; do not edit. */", f"#ifndef {up}_MODEL_H",
             f"#define {up}_MODEL_H", "", f"#define {up}_M {m}  /* joints */",
             f"#define {up}_N {n}  /* active joints */",
             f"#define {up}_ACTIVE {{{', '.join(map(str, spec.active))}}}",
             f"#define {up}_N_PARAMS {len(spec.param_names)}",
             f"#define {up}_PARAMS_DEFAULT {_c_array(spec.param_values)}"]
    lines += [f"#define {up}_P_{name.upper()} {i}" for i, name in enumerate(spec.param_names)]
    lines += [f"#define {up}_FAULT_{name} {code}  /* {text} */" for code, name, text in FAULTS]
    for c in compiled:
        kernel = c.kernel.name
        tag = f"{up}_{kernel.upper()}"
        lines.append("")
        lines += [f"#define {tag}_LEN_{name.upper()} {size}"
                  for name, size, _ in arguments(c.kernel)]
        ctrl = BY_NAME.get(kernel)
        if ctrl is None:
            continue
        lines.append(f"#define {tag}_N_GAINS {len(ctrl.gain_vector)}")
        lines += [f"#define {tag}_G_{g.upper()} {i}" for i, g in enumerate(ctrl.gain_vector)]
        defaults = [v for g in ctrl.gains for v in _gain_default_slots(g)]
        lines.append(f"#define {tag}_GAINS_DEFAULT {_c_array(defaults)}")
        offset = 0
        for block, size in ctrl.diag_layout(m, n):
            lines.append(f"#define {tag}_DIAG_{block.upper()} {offset}  /* {size} entries */")
            offset += size
    return "\n".join(lines + _scenario_lines(spec) + ["", "#endif", ""])


def _scenario_lines(spec) -> list[str]:
    """The paper's scenarios that fit this model and its ``track`` scenario with the default
    options, as constants (their one definition is ``ftsm_fast.core.scenarios``), so a C closed loop
    needs no copy of them."""
    from ftsm_fast.core.scenarios import SCENARIOS, fits, track

    up, m, n = spec.name.upper(), spec.m, len(spec.active)
    lines = []
    for sc in [*SCENARIOS.values(), track(m, spec.active, spec.brakes)]:
        if not fits(sc, m, n):
            continue
        tag = f"{up}_SCENARIO_{sc.name.upper()}"
        amp, omega, phase, offset = zip(*sc.ref, strict=True)
        lines += ["", f"/* Scenario {sc.name}: {sc.title} ({sc.figures}), plant '{sc.plant}'."
                  " q_d = AMP sin(OMEGA t + PHASE) + OFFSET; tau1 = TAU[0] cos(TAU[1] t) + TAU[2]"
                  " on every joint. */",
                  f"#define {tag}_Q0 {_c_array(sc.q0)}", f"#define {tag}_QD0 {_c_array(sc.qd0)}",
                  f"#define {tag}_AMP {_c_array(amp)}", f"#define {tag}_OMEGA {_c_array(omega)}",
                  f"#define {tag}_PHASE {_c_array(phase)}",
                  f"#define {tag}_OFFSET {_c_array(offset)}",
                  f"#define {tag}_TAU {_c_array(sc.tau)}"]
        lines.append(f"#define {tag}_H1_0 {sc.h1_0!r}" if sc.free else
                     f"#define {tag}_DELTA0 {_c_array(sc.delta0)}")
    return lines


def _gain_default_slots(gain) -> tuple[float, ...]:
    """A gain's default as it sits in the gain vector (an odd rational: numerator, denominator)."""
    if gain.kind != "odd_rational":
        return (gain.default,)
    from fractions import Fraction

    frac = Fraction(gain.default).limit_denominator(1000)
    return (float(frac.numerator), float(frac.denominator))


def part(program: Program, model: str) -> str:
    """One kernel's ``casadi.Function`` (:func:`to_function`), serialised."""
    return to_function(program, model).serialize()


def emit(compiled: list[Compiled], spec, out_dir: Path) -> list[Path]:
    """Write ``<kernel>.casadi``, ``c/<model>.c``, ``c/<model>.h`` and ``c/<model>_model.h``."""
    model = spec.name
    (out_dir / "c").mkdir(parents=True, exist_ok=True)
    written = []
    functions = [ca.Function.deserialize(c.parts[__name__]) for c in compiled]
    for fn in functions:
        path = out_dir / f"{fn.name()[len(model) + 1:]}.casadi"
        fn.save(str(path))
        written.append(path)
    gen = ca.CodeGenerator(f"{model}.c", {"with_header": True, "casadi_real": "double",
                                          "casadi_int": "long long int", "prefix": f"{model}_"})
    for fn in functions:
        gen.add(fn)
    gen.generate(str(out_dir / "c") + "/")
    header = out_dir / "c" / f"{model}_model.h"
    header.write_text(model_header(compiled, spec))
    return written + [out_dir / "c" / f"{model}.c", out_dir / "c" / f"{model}.h", header]
