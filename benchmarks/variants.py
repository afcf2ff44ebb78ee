"""The ways to compute one observer + controller sample, each with a correctness run and a timer.

Our variants call the step's lumped twin ``step_lumped`` (the hot path: parameters lumped once,
:mod:`codegen.lumping`); ``numba_loop_raw`` and ``c_loop_raw`` time the raw ``step`` in the same
loops, side by side, and the ``lambdify`` variant lambdifies the raw step's expressions.

Every variant implements ``run(inputs, count) -> (latencies_ns, u, state_next)``: ``count``
samples with the controller state fed back; latencies (int64, shape (count,)) are per call, u
and state_next of shape (k, n) and (k, 2n) for the samples it keeps. Inputs are prepared outside
the timed region; outputs are what the next call needs.
"""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp
from numba import njit

from benchmarks import cbuild
from benchmarks.inputs import ORDER, ORDER_RAW, Inputs
from ftsm_fast import load_model
from ftsm_fast.testing.numpy_reference import law44_step


def _python_loop(x: Inputs, count: int, prepare, call, read, n: int = 2, raw: bool = False):
    """The timing loop of the Python-called variants: ``prepare(inputs) -> args`` untimed, then
    ``call(*args)`` timed, then ``read(result) -> (u, state_next)`` untimed; the observer state is
    fed back (inputs of the lumped twin, or ``raw``: of the raw step)."""
    state = x.state0.copy()
    lat = np.empty(count, dtype=np.int64)
    U, OBS = np.empty((count, n)), np.empty((count, 2 * n))
    clock = time.perf_counter_ns
    for k in range(count):
        args = prepare(x.sample(k, state, raw))
        t0 = clock()
        result = call(*args)
        lat[k] = clock() - t0
        u, state_next = read(result)
        U[k], OBS[k] = u, state_next
        state = np.array(state_next, dtype=float)
    return lat, U, OBS


class NumbaPython:
    """Our Numba step called from a Python loop with preallocated buffers (dispatch included)."""

    name = "numba_py"

    def __init__(self) -> None:
        self.model = load_model("arm3")
        self.step = self.model.kernels.step_lumped

    def run(self, x: Inputs, count: int):
        u, state_next, diag, fault = self.model.output_buffers("step_lumped")

        def prepare(a):
            return (*a.values(), u, state_next, diag, fault)

        return _python_loop(x, count, prepare, self.step, lambda _: (u, state_next), self.model.n)


class PyCall:
    """The recommended Python call (``Model.py_call``): the generated C step as a CPython
    extension bound to packed buffers; inputs written into views of its input buffer (untimed),
    ``run()`` timed."""

    name = "py_call"

    def __init__(self) -> None:
        self.model = load_model("arm3")
        self.step = self.model.py_call("step")

    def run(self, x: Inputs, count: int):
        step = self.step

        def prepare(a):
            for key, value in a.items():
                getattr(step, key)[:] = value
            return ()

        return _python_loop(x, count, prepare, step.run, lambda _: (step.u, step.state_next),
                            self.model.n)


def _clock():
    lib = ctypes.CDLL(str(cbuild.clock_library()))
    lib.now_ns.restype = ctypes.c_longlong
    lib.now_ns.argtypes = []
    return lib.now_ns


class NumbaLoop:
    """Our step inside a compiled loop, each call timed with a monotonic clock (pure compute)."""

    name = "numba_loop"
    kernel = "step_lumped"

    def __init__(self) -> None:
        self.model = load_model("arm3")
        self._compile(self._step())

    def _step(self):
        return getattr(self.model.kernels, self.kernel)

    def _compile(self, step) -> None:
        now = _clock()

        @njit
        def loop(T, Q, QD, QR, QDR, QDDR, e0, gains, params, dt, state, count, lat, U, OBS,
                 outs):
            u, state_next, diag, fault = outs
            K = T.shape[0]
            for k in range(count):
                j = k % K
                q, qd, qr, qdr, qddr = Q[j], QD[j], QR[j], QDR[j], QDDR[j]
                t0 = now()
                step(T[j], q, qd, state, qr, qdr, qddr, e0, gains, params, dt, u, state_next, diag,
                     fault)
                lat[k] = now() - t0
                U[k, :] = u
                OBS[k, :] = state_next
                state[:] = state_next

        self.loop = loop

    def run(self, x: Inputs, count: int):
        n = self.model.n
        lat = np.empty(count, dtype=np.int64)
        U, OBS = np.empty((count, n)), np.empty((count, 2 * n))
        params = x.params if self.kernel == "step" else x.lumped
        self.loop(x.t, x.q, x.qd, x.q_ref, x.qd_ref, x.qdd_ref, x.e0, x.gains, params, x.dt,
                  x.state0.copy(), count, lat, U, OBS,
                  tuple(self.model.output_buffers(self.kernel)))
        return lat, U, OBS


class NumbaLoopRaw(NumbaLoop):
    """The raw ``step`` (parameters not lumped) in the same compiled loop, side by side."""

    name = "numba_loop_raw"
    kernel = "step"


class NumbaLoopUnchecked(NumbaLoop):
    """The same step generated without its entry checks (argument lengths, value ranges), only
    to measure what they cost (generated/ always has them): the same loop, timed side by side
    with ``numba_loop``."""

    name = "numba_loop_unchecked"

    def _step(self):
        import importlib.util

        from codegen.emit import numba_backend
        from codegen.emit.cse import optimize
        from codegen.ir import RCOND_MIN
        from codegen.kernels import KernelBuilder
        from codegen.model import derive
        from ftsm_fast.describe.descriptions import load_spec

        spec = load_spec("arm3")
        program = optimize(next(k for k in KernelBuilder(derive(spec)).all_kernels()
                                if k.name == self.kernel))
        src = numba_backend.source([program], spec.name, spec.param_names, RCOND_MIN,
                                   numba_backend.NumbaConfig(cache=False, entry_checks=False))
        self._tmp = tempfile.TemporaryDirectory()
        path = Path(self._tmp.name) / "unchecked_step.py"
        path.write_text(src)
        mspec = importlib.util.spec_from_file_location("unchecked_step", path)
        module = importlib.util.module_from_spec(mspec)
        mspec.loader.exec_module(module)
        return getattr(module, self.kernel)


class CLoop:
    """The generated C step in a C loop (built with gcc -O2), clock_gettime around each call."""

    name = "c_loop"
    kernel = "step_lumped"

    def __init__(self) -> None:
        self.exe = cbuild.step_loop(self.kernel)

    def run(self, x: Inputs, count: int):
        n = 2
        obs_rows = np.tile(x.state0, (x.K, 1))
        with tempfile.TemporaryDirectory() as tmp:
            fin, fout = Path(tmp) / "in.bin", Path(tmp) / "out.bin"
            rows = x.rows(obs_rows, raw=self.kernel == "step")
            np.concatenate([[rows.shape[0], rows.shape[1]], rows.ravel()]).tofile(fin)
            subprocess.run([str(self.exe), str(fin), str(fout), str(count)], check=True)
            raw = fout.read_bytes()
        lat = np.frombuffer(raw[: 8 * count], dtype=np.int64).copy()
        keep = min(x.K, count)
        out = np.frombuffer(raw[8 * count:], dtype=np.float64).reshape(keep, 3 * n)
        return lat, out[:, :n], out[:, n:]


class CLoopRaw(CLoop):
    """The raw ``step`` in the same C loop, side by side."""

    name = "c_loop_raw"
    kernel = "step"


class CasadiNumpy:
    """``casadi.Function`` called with NumPy arrays, outputs converted back (the common route)."""

    name = "casadi_numpy"

    def __init__(self) -> None:
        self.fn = load_model("arm3", backend="casadi").casadi_function("step_lumped")

    def run(self, x: Inputs, count: int):
        def read(res):  # DM → NumPy, as a user needs the command as an array
            return np.asarray(res[0]).ravel(), np.asarray(res[1]).ravel()

        return _python_loop(x, count, lambda a: [a[name] for name in ORDER], self.fn, read)


class CasadiBuffer:
    """The compiled C library through ``casadi.external`` and ``Function.buffer()`` (the
    low-overhead CasADi route): inputs and outputs are bound once, each call is one trigger."""

    name = "casadi_buffer"

    def __init__(self) -> None:
        import casadi

        self.fn = casadi.external("arm3_step_lumped", str(cbuild.step_library()))

    def run(self, x: Inputs, count: int):
        bufs = {name: np.zeros(np.atleast_1d(np.asarray(v, float)).size)
                for name, v in x.sample(0, x.state0).items()}
        outs = [np.zeros(self.fn.nnz_out(i)) for i in range(self.fn.n_out())]
        buf, trigger = self.fn.buffer()
        for i, name in enumerate(ORDER):
            buf.set_arg(i, memoryview(bufs[name]))
        for i, arr in enumerate(outs):
            buf.set_res(i, memoryview(arr))
        state = x.state0.copy()
        lat = np.empty(count, dtype=np.int64)
        U, OBS = np.empty((count, 2)), np.empty((count, 4))
        clock = time.perf_counter_ns
        for k in range(count):
            for name, v in x.sample(k, state).items():
                bufs[name][:] = v
            t0 = clock()
            trigger()
            lat[k] = clock() - t0
            U[k], OBS[k] = outs[0], outs[1]
            state = outs[1].copy()
        return lat, U, OBS


class Lambdify:
    """SymPy ``lambdify(cse=True)`` of the same step expressions (no fault guard)."""

    name = "lambdify"

    def __init__(self) -> None:
        from codegen.kernels import KernelBuilder
        from codegen.model import derive
        from ftsm_fast.describe.descriptions import load_spec

        kernel = next(k for k in KernelBuilder(derive(load_spec("arm3"))).all_kernels()
                      if k.name == "step")
        subs: dict = {}
        for sym, expr in kernel.defs:
            subs[sym] = expr.xreplace(subs)
        outs = dict(kernel.outputs)
        exprs = [e.xreplace(subs) for e in outs["u"] + outs["state_next"]]
        args = [syms[0] if name in ("t", "dt") else syms for name, syms in kernel.inputs]
        self.fn = sp.lambdify(args, exprs, modules="numpy", cse=True)

    def run(self, x: Inputs, count: int):
        return _python_loop(x, count, lambda a: [a[name] for name in ORDER_RAW], self.fn,
                            lambda out: (out[:2], out[2:]), raw=True)


class PinocchioNumpy:
    """How a Pinocchio user writes it: computeMinverse + nonLinearEffects, the law in NumPy."""

    name = "pinocchio_numpy"

    def __init__(self) -> None:
        import pinocchio as pin

        from ftsm_fast.testing.engines import pinocchio_model

        model = load_model("arm3")
        self.pin = pin
        self.model = pinocchio_model(3, model.param_names, model.params)
        self.data = self.model.createData()

    def run(self, x: Inputs, count: int):
        pin, model, data = self.pin, self.model, self.data
        g = dict(zip(x.gain_names, x.gains, strict=True))

        def call(a):
            Minv = pin.computeMinverse(model, data, a["q"])
            Minv = np.triu(Minv) + np.triu(Minv, 1).T  # Pinocchio fills the upper triangle
            nle = pin.nonLinearEffects(model, data, a["q"], a["qd"])
            return law44_step(Minv, nle, (0, 1), a, g)

        return _python_loop(x, count, lambda a: (a,), call,
                            lambda out: (out["u"], out["state_next"]), raw=True)


ALL = (NumbaPython, PyCall, NumbaLoop, NumbaLoopUnchecked, NumbaLoopRaw, CLoop, CLoopRaw,
       CasadiNumpy, CasadiBuffer, Lambdify, PinocchioNumpy)
