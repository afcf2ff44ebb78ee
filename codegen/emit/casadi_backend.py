"""CasADi backend: optimised programs → ``casadi.Function`` (saved ``.casadi``) and C sources.

The SX graph is built from the same optimised :class:`~codegen.emit.cse.Program` the Numba
backend prints, so both targets evaluate one expression DAG. Guards use ``if_else``, which CasADi
emits as a C conditional, so a NaN on the unselected branch never leaks into an output.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import sympy as sp

from codegen.emit.cse import Program
from codegen.kernels import (
    FAULT_ILL_CONDITIONED,
    FAULT_NONFINITE_INPUT,
    FAULT_NONFINITE_OUTPUT,
    RCOND_MIN,
)


@dataclass(frozen=True)
class CasadiConfig:
    """Code-generator options (``casadi.CodeGenerator``)."""

    with_header: bool = True
    casadi_real: str = "double"
    casadi_int: str = "long long int"


def _to_sx(expr: sp.Expr, env: dict[sp.Symbol, ca.SX], memo: dict) -> ca.SX:
    """Translate one SymPy expression into SX over the symbols in ``env``."""
    if expr in memo:
        return memo[expr]
    if expr.is_Symbol:
        out = env[expr]
    elif expr.is_Number:
        out = ca.SX(float(expr))
    elif isinstance(expr, sp.Add):
        out = _to_sx(expr.args[0], env, memo)
        for a in expr.args[1:]:
            out = out + _to_sx(a, env, memo)
    elif isinstance(expr, sp.Mul):
        out = _to_sx(expr.args[0], env, memo)
        for a in expr.args[1:]:
            if a.is_Pow and a.exp.is_Number and a.exp < 0:
                out = out / _to_sx(1 / a, env, memo)
            else:
                out = out * _to_sx(a, env, memo)
    elif isinstance(expr, sp.Pow):
        base = _to_sx(expr.base, env, memo)
        ex = expr.exp
        if ex == sp.Rational(1, 2):
            out = ca.sqrt(base)
        elif ex.is_Integer and int(ex) == 2:
            out = base * base
        elif ex.is_Integer and int(ex) == -1:
            out = 1 / base
        elif ex.is_Integer:
            out = ca.constpow(base, float(ex))
        else:
            out = ca.power(base, _to_sx(ex, env, memo))
    elif isinstance(expr, sp.sin):
        out = ca.sin(_to_sx(expr.args[0], env, memo))
    elif isinstance(expr, sp.cos):
        out = ca.cos(_to_sx(expr.args[0], env, memo))
    elif isinstance(expr, sp.tanh):
        out = ca.tanh(_to_sx(expr.args[0], env, memo))
    elif isinstance(expr, sp.Max | sp.Min):
        fold = ca.fmax if isinstance(expr, sp.Max) else ca.fmin
        out = _to_sx(expr.args[0], env, memo)
        for a in expr.args[1:]:
            out = fold(out, _to_sx(a, env, memo))
    elif isinstance(expr, sp.exp):
        out = ca.exp(_to_sx(expr.args[0], env, memo))
    elif isinstance(expr, sp.Abs):
        out = ca.fabs(_to_sx(expr.args[0], env, memo))
    elif isinstance(expr, sp.sign):
        out = ca.sign(_to_sx(expr.args[0], env, memo))
    else:
        raise TypeError(f"casadi backend: unsupported expression {type(expr).__name__}: {expr}")
    memo[expr] = out
    return out


def _all_finite(x: ca.SX) -> ca.SX:
    """1 where every entry is finite (|x| < inf is false for inf and NaN)."""
    ok = ca.SX(1)
    for i in range(x.numel()):
        ok = ca.logic_and(ok, ca.fabs(x[i]) < ca.inf)
    return ok


def to_function(program: Program, model: str) -> ca.Function:
    """A named-input/named-output ``casadi.Function`` ``<model>_<kernel>`` for one program."""
    k = program.kernel
    env: dict[sp.Symbol, ca.SX] = {}
    args = []
    for name, syms in k.inputs:
        x = ca.SX.sym(name, len(syms))
        args.append(x)
        for i, s in enumerate(syms):
            env[s] = x[i]
    memo: dict = {}
    for sym, expr in program.assignments:
        env[sym] = _to_sx(expr, env, memo)
    outs = {name: ca.vertcat(*[_to_sx(e, env, memo) for e in exprs])
            for name, exprs in program.outputs}
    if k.guard:
        g = k.guard
        arg = dict(zip([n for n, _ in k.inputs], args, strict=True))
        ok_in = _all_finite(ca.vertcat(*[arg[n] for n in g.finite_inputs]))
        ok_cond = outs.pop(g.rcond_output) > RCOND_MIN
        ok_out = _all_finite(ca.vertcat(*outs.values()))
        fault = ca.if_else(ca.logic_not(ok_in), FAULT_NONFINITE_INPUT,
                           ca.if_else(ca.logic_not(ok_cond), FAULT_ILL_CONDITIONED,
                                      ca.if_else(ca.logic_not(ok_out), FAULT_NONFINITE_OUTPUT, 0)))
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


def model_header(model: str, param_names, param_values, gains: dict[str, tuple]) -> str:
    """``c/<model>_model.h``: parameter vector defaults and the index of every parameter and gain,
    so a C caller needs neither Python nor the manifest."""
    up = model.upper()
    lines = [f"/* Parameters and gain layout of model {model}. Generated by `python -m codegen"
             " build`; do not edit. */", f"#ifndef {up}_MODEL_H", f"#define {up}_MODEL_H", "",
             f"#define {up}_N_PARAMS {len(param_names)}",
             f"#define {up}_PARAMS_DEFAULT {{{', '.join(repr(float(v)) for v in param_values)}}}"]
    lines += [f"#define {up}_P_{name.upper()} {i}" for i, name in enumerate(param_names)]
    for kernel, names in gains.items():
        lines.append(f"#define {up}_{kernel.upper()}_N_GAINS {len(names)}")
        lines += [f"#define {up}_{kernel.upper()}_G_{g.upper()} {i}" for i, g in enumerate(names)]
    return "\n".join(lines + ["", "#endif", ""])


def emit(programs: list[Program], model: str, out_dir: Path,
         config: CasadiConfig | None = None) -> list[Path]:
    """Write ``<kernel>.casadi`` files and ``c/<model>.c``, ``c/<model>.h``; return the paths."""
    config = config or CasadiConfig()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "c").mkdir(exist_ok=True)
    written = []
    functions = [to_function(p, model) for p in programs]
    for fn in functions:
        path = out_dir / f"{fn.name()[len(model) + 1:]}.casadi"
        fn.save(str(path))
        written.append(path)
    gen = ca.CodeGenerator(f"{model}.c", {"with_header": config.with_header,
                                          "casadi_real": config.casadi_real,
                                          "casadi_int": config.casadi_int,
                                          "prefix": f"{model}_"})
    for fn in functions:
        gen.add(fn)
    gen.generate(str(out_dir / "c") + "/")
    written += [out_dir / "c" / f"{model}.c", out_dir / "c" / f"{model}.h"]
    return written
