"""Straight-line kernel bodies compiled to LLVM IR directly, as Numba intrinsics.

A generated kernel's arithmetic is thousands of scalar operations with no loop and few
branches. Numba's own frontend types, SSA-rewrites and lowers them one Python-level operation at
a time, about 2 ms each for a 7-joint arm (measured: forward dynamics 4.4 s, the law-44 step
8.4 s of compilation, LLVM's optimisation a small part of it). :func:`straight_line` takes the
body as text in the small subset of Python the generator writes and emits the LLVM IR for it
itself, once, when Numba compiles the kernel that calls it; Numba then optimises, caches and
links it like any other code. The kernel around it (argument checks, fault outputs) stays
ordinary Numba code.

The body language, one statement a line:

* ``name = expr`` — a float64 (or, for comparisons and ``&``, a boolean) value;
* ``array[i] = expr`` — a store into an output array (``i`` an integer literal);
* ``_fault_unless(cond, code)`` — the body returns ``code`` unless ``cond`` holds; it returns 0
  after its last statement.

Expressions: float and integer literals (read as float64), names, ``array[i]`` loads, ``+ - * /
**`` and ``%`` (Python's floored modulo) on floats, unary ``-``, comparisons ``> >= < <= == !=``
(one operator each; NaN compares false, ``!=`` true, as in Python), ``&`` and ``not`` on
booleans, and the calls ``math.sin cos tan atan exp log sqrt tanh isfinite``, ``abs``, ``max``,
``min`` (two arguments, Python's order: ``max(a, b)`` is ``b if b > a else a``) and ``_sign``
(sign(±0) = ±0, sign(NaN) = NaN). Every operation is IEEE-754 double in the order written, with
no fast-math flags, so the values are those Numba compiles from the same text (a division by
zero gives inf or NaN, never an exception).

This file is the one source of that compiler: the Numba backend copies it, below this
docstring, into every generated ``kernels.py``, so generated code imports only the standard
library, Numba and its llvmlite.
"""

import ast

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_F64 = ir.DoubleType()
_I64 = ir.IntType(64)
_BIN = {ast.Add: "fadd", ast.Sub: "fsub", ast.Mult: "fmul", ast.Div: "fdiv"}
_CMP = {ast.Gt: ">", ast.GtE: ">=", ast.Lt: "<", ast.LtE: "<=", ast.Eq: "=="}
#: math functions → LLVM intrinsic (llvm.<name>.f64) or C library function
_INTRINSIC = {"sin", "cos", "exp", "log", "sqrt"}
_LIBM = {"tan", "tanh", "atan"}


class BodyError(ValueError):
    """A body uses something outside the straight-line language (a generator bug)."""


class _Emitter:
    """Emits one body into the builder of the function that calls it."""

    def __init__(self, builder: ir.IRBuilder, names: dict):
        self.b = builder
        self.names = names  # name → LLVM value (scalars) or ("array", data pointer)
        self.exits: list[tuple[ir.Block, ir.Constant]] = []

    def _fn(self, name: str, nargs: int = 1) -> ir.Function:
        module = self.b.module
        if name in _LIBM:
            return cgutils.get_or_insert_function(
                module, ir.FunctionType(_F64, [_F64] * nargs), name)
        return module.declare_intrinsic(f"llvm.{name}", [_F64])

    def expr(self, node):
        b = self.b
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return ir.Constant(_F64, float(node.value))
        if isinstance(node, ast.Name):
            try:
                value = self.names[node.id]
            except KeyError:
                raise BodyError(f"name {node.id!r} used before it is assigned") from None
            if isinstance(value, tuple):
                raise BodyError(f"array {node.id!r} used as a value")
            return value
        if isinstance(node, ast.Subscript):
            return b.load(self._element(node))
        if isinstance(node, ast.UnaryOp):
            a = self.expr(node.operand)
            if isinstance(node.op, ast.USub):
                return b.fneg(a)
            if isinstance(node.op, ast.Not):
                return b.not_(a)
        if isinstance(node, ast.BinOp):
            x, y = self.expr(node.left), self.expr(node.right)
            op = type(node.op)
            if op in _BIN:
                return getattr(b, _BIN[op])(x, y)
            if op is ast.Pow:
                return b.call(self.b.module.declare_intrinsic("llvm.pow", [_F64]), (x, y))
            if op is ast.Mod:
                return self._mod(x, y)
            if op is ast.BitAnd:
                return b.and_(x, y)
        if isinstance(node, ast.Compare) and len(node.ops) == 1:
            x, y = self.expr(node.left), self.expr(node.comparators[0])
            if isinstance(node.ops[0], ast.NotEq):
                return b.fcmp_unordered("!=", x, y)
            return b.fcmp_ordered(_CMP[type(node.ops[0])], x, y)
        if isinstance(node, ast.Call) and not node.keywords:
            return self._call(ast.unparse(node.func), [self.expr(a) for a in node.args])
        raise BodyError(f"not in the straight-line language: {ast.unparse(node)!r}")

    def _call(self, name: str, args: list):
        b = self.b
        if name.startswith("math."):
            fn = name[5:]
            if fn == "isfinite":
                diff = b.fsub(args[0], args[0])  # 0 for finite x, NaN for inf and NaN
                return b.fcmp_ordered("==", diff, diff)
            if fn in _INTRINSIC or fn in _LIBM:
                return b.call(self._fn(fn), args)
        if name == "abs":
            return b.call(b.module.declare_intrinsic("llvm.fabs", [_F64]), args)
        if name in ("max", "min") and len(args) == 2:
            a, v = args  # Python's order: the second wins only if strictly beyond the first
            return b.select(b.fcmp_ordered(">" if name == "max" else "<", v, a), v, a)
        if name == "_sign":
            x = args[0]
            zero = ir.Constant(_F64, 0.0)
            neg = b.select(b.fcmp_ordered("<", x, zero), ir.Constant(_F64, -1.0), x)
            return b.select(b.fcmp_ordered(">", x, zero), ir.Constant(_F64, 1.0), neg)
        raise BodyError(f"unknown call {name}({len(args)} arguments)")

    def _mod(self, x, y):
        """Python's float x % y: the remainder with the sign of y (fmod, then corrected)."""
        b = self.b
        zero = ir.Constant(_F64, 0.0)
        rem = b.frem(x, y)
        wrong_sign = b.xor(b.fcmp_ordered("<", y, zero), b.fcmp_ordered("<", rem, zero))
        fixed = b.select(wrong_sign, b.fadd(rem, y), rem)
        signed_zero = b.call(b.module.declare_intrinsic("llvm.copysign", [_F64],
                                                        ir.FunctionType(_F64, [_F64, _F64])),
                             (zero, y))
        return b.select(b.fcmp_unordered("!=", rem, zero), fixed, signed_zero)

    def _element(self, node: ast.Subscript):
        if not (isinstance(node.value, ast.Name) and isinstance(node.slice, ast.Constant)
                and isinstance(node.slice.value, int)):
            raise BodyError(f"only array[integer literal] is allowed: {ast.unparse(node)!r}")
        ptr = self.names.get(node.value.id)
        if not isinstance(ptr, tuple):
            raise BodyError(f"{node.value.id!r} is not an array argument")
        return self.b.gep(ptr[1], [ir.Constant(_I64, node.slice.value)], inbounds=True)

    def statement(self, node):
        b = self.b
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target = node.targets[0]
            value = self.expr(node.value)
            if isinstance(target, ast.Name):
                self.names[target.id] = value
                return
            if isinstance(target, ast.Subscript):
                b.store(value, self._element(target))
                return
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) \
                and ast.unparse(node.value.func) == "_fault_unless":
            cond, code = node.value.args
            holds = self.expr(cond)
            go_on = b.append_basic_block("ok")
            self.exits.append((b.block, ir.Constant(_I64, int(code.value))))
            b.cbranch(holds, go_on, self.done)
            b.position_at_end(go_on)
            return
        raise BodyError(f"not a body statement: {ast.unparse(node)!r}")

    def body(self, tree: ast.Module):
        """Emit every statement; returns the i64 code (0: every check held)."""
        b = self.b
        self.done = b.append_basic_block("done")  # where every exit meets; the caller goes on
        for node in tree.body:
            self.statement(node)
        last = b.block
        b.branch(self.done)
        b.position_at_end(self.done)
        code = b.phi(_I64)
        for block, value in self.exits:
            code.add_incoming(value, block)
        code.add_incoming(ir.Constant(_I64, 0), last)
        return code


def straight_line(name: str, arguments: tuple[str, ...], body: str):
    """A Numba intrinsic running ``body`` (the language above) on a tuple of the kernel's
    arguments named ``arguments`` (float64 scalars and C-contiguous float64 or int64 arrays,
    in that order); it returns the int64 code of the first failed ``_fault_unless``, or 0.
    The text is parsed and emitted when a kernel calling it is compiled, never on import."""

    def typer(typingctx, args):
        if not isinstance(args, types.BaseTuple) or len(args) != len(arguments):
            raise BodyError(f"{name}: expected a tuple of {len(arguments)} arguments")

        def codegen(context, builder, sig, llargs):
            names = {}
            for i, (arg, ty) in enumerate(zip(arguments, sig.args[0].types, strict=True)):
                value = builder.extract_value(llargs[0], i)
                if isinstance(ty, types.Array):
                    names[arg] = ("array", context.make_array(ty)(context, builder, value).data)
                else:
                    names[arg] = value
            return _Emitter(builder, names).body(ast.parse(body))

        return types.int64(args), codegen

    typer.__name__ = f"_body_{name}"
    return intrinsic(typer)
