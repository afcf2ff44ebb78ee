"""m = 2…6 links, all active and with the last joint passive: derivation and build time (derive,
kernel IR, trig + CSE, Numba source of B⁻¹, f and the step), op counts and compiled ns per call
of B⁻¹, f and the step, beside Pinocchio's aba and computeMinverse + nle."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

from codegen.controllers import BY_NAME
from codegen.emit import numba_backend
from codegen.emit.cse import op_counts, optimize
from codegen.ir import RCOND_MIN, arguments
from codegen.kernels import KernelBuilder
from codegen.model import derive
from ftsm_fast.describe.spec import uniform_spec

KERNELS = ("mass_matrix_inv", "f", "step")


def kernel_timer(fn, args, reps: int):
    """A function timing one batch of ``reps`` calls of a kernel in a compiled loop (batch
    time: no per-call clock), in ns per call; compiled once, here."""

    @njit
    def loop(reps, q, *rest):
        for k in range(reps):
            q[0] = 0.1 + 1e-9 * k
            fn(q, *rest)

    loop(2, *args)
    return lambda: _timed(loop, reps, args)


def time_kernel(fn, args, reps: int) -> float:
    """ns per call of a kernel in a compiled loop, the median of :data:`REPEATS` batches."""
    timer = kernel_timer(fn, args, reps)
    return float(np.median([timer() for _ in range(REPEATS)]))


#: Batches timed per kernel; their median is the figure (a preemption moves one batch only).
REPEATS = 5


def _timed(loop, reps: int, args) -> float:
    t0 = time.perf_counter()
    loop(reps, *args)
    return (time.perf_counter() - t0) / reps * 1e9


def step_args(arguments, params: np.ndarray):
    """The step's arguments, sized from its argument list ``(name, size, kind)``: a mid-range
    state, the registry's default gains."""
    gains = np.array([g.default for g in BY_NAME["step"].gains])
    fill = {"t": 0.1, "dt": 1e-4, "gains": gains, "params": params, "q_ref": 0.2, "e0": 0.1,
            "qd": 0.0, "state": 0.0, "qd_ref": 1.0, "qdd_ref": 1.0}
    args = []
    for name, size, kind in arguments:
        if name == "q":
            args.append(np.linspace(0.1, 0.5, size))
        elif kind == "scalar" or name in ("gains", "params"):
            args.append(fill[name])
        elif kind == "fault":
            args.append(np.zeros(size, dtype=np.int64))
        else:
            args.append(np.full(size, fill.get(name, 0.0)))
    return tuple(args)


def time_step(step, args, reps: int, what: str) -> float:
    """ns per call of a step kernel in a compiled loop (the median of :data:`REPEATS`
    batches); refuses a step that faults."""
    timer = step_timer(step, args, reps, what)
    return float(np.median([timer() for _ in range(REPEATS)]))


def step_timer(step, args, reps: int, what: str):
    """:func:`kernel_timer` of a step kernel; refuses a step that faults."""

    @njit
    def step_loop(reps, t, q, qd, state, qr, qdr, qddr, e0, g, p, dt, u, on, dg, fl):
        for k in range(reps):
            q[0] = 0.1 + 1e-9 * k
            step(t, q, qd, state, qr, qdr, qddr, e0, g, p, dt, u, on, dg, fl)

    step_loop(2, *args)
    if args[-1][0] != 0:
        raise RuntimeError(f"{what}: the step reports fault {args[-1][0]}; timing a faulting"
                           " step would be worthless")
    return lambda: _timed(step_loop, reps, args)


def scale_one(m: int, passive: tuple[int, ...], reps: int, pin_peer: Path | None) -> dict:
    spec = uniform_spec(m, passive=passive)
    t0 = time.perf_counter()
    sym = derive(spec)
    derive_s = time.perf_counter() - t0
    kb = KernelBuilder(sym)
    kernels = [k for k in kb.dynamics_kernels() if k.name in KERNELS[:2]]
    kernels.append(kb.braked_step_kernel(BY_NAME["step"]))
    programs = [optimize(k) for k in kernels]
    src = numba_backend.source(programs, spec.name, spec.param_names, RCOND_MIN)
    build_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"scaled_{m}_{len(passive)}.py"
        path.write_text(src)
        mspec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(mspec)
        sys.modules[path.stem] = mod
        mspec.loader.exec_module(mod)
        params = np.array(spec.param_values)
        q = np.linspace(0.1, 0.5, m)
        ns = {
            "mass_matrix_inv": time_kernel(mod.mass_matrix_inv, (q, params, np.zeros(m * m)),
                                           reps),
            "f": time_kernel(mod.f, (q, np.ones(m), params, np.zeros(m)), reps),
            "step": time_step(mod.step, step_args(arguments(programs[-1].kernel),
                                                  params), reps, f"m={m}"),
        }
    row = {"m": m, "passive": list(passive), "derive_s": derive_s, "build_s": build_s,
           "ops": {p.kernel.name: sum(op_counts(p).values()) for p in programs},
           "ns": ns, "pinocchio_aba_ns": None, "pinocchio_minv_nle_ns": None}
    if pin_peer is not None:
        out = subprocess.run([str(pin_peer), str(reps), str(m), *map(repr, spec.param_values)],
                             capture_output=True, text=True, check=True).stdout
        vals = dict(line.split() for line in out.splitlines())
        row["pinocchio_aba_ns"] = float(vals["aba_ns"])
        row["pinocchio_minv_nle_ns"] = float(vals["minv_nle_ns"])
    return row


def scaling(ms, reps: int, pin_peer: Path | None, progress=print) -> list[dict]:
    rows = []
    for m in ms:
        for passive in ((), (m - 1,)):
            if m - len(passive) < 1:
                continue
            progress(f"  scaling m={m} passive={list(passive)}")
            rows.append(scale_one(m, passive, reps, pin_peer))
    return rows
