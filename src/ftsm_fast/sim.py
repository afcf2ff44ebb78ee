"""Sampled-data closed loop: controller at a fixed rate with zero-order hold, plant integrated
between samples by RK4 substeps with the *plant's* parameters (which may differ from the
controller's nominal ones). The whole loop runs compiled: ``generated/<model>/sim_loop.py``,
emitted by codegen next to the kernels it calls, cached on disk by Numba.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np

from ftsm_fast.loader import Model
from ftsm_fast.plants import plant_code

#: Stop reasons returned by the generated loop (generated/<model>/sim_loop.py).
DONE, DIVERGED, CONTROLLER_FAULT = 1, 2, 3
#: |q| or |q̇| beyond this is divergence, whatever the cause (the loop's DIVERGENCE_LIMIT).
DIVERGENCE_LIMIT = 1e6


class SimulationError(RuntimeError):
    """The simulation stopped: non-finite or diverging state, or a controller fault."""


@dataclass
class Trajectory:
    """Recorded samples of one run. Row k is the controller sample at ``t[k]``."""

    t: np.ndarray          # (N,)
    q: np.ndarray          # (N, m) measured at the sample
    qd: np.ndarray         # (N, m)
    q_ref: np.ndarray      # (N, n_ref)
    u: np.ndarray          # (N, n) held over [t_k, t_k + T)
    diag: np.ndarray       # (N, n_diag): braked [s, ṡ, σ, δ, D̂]; free [s1, ṡ1, σ3]
    cstate: np.ndarray     # (N, n_c): observer [z, δ_prev] or ĥ1
    fault: np.ndarray      # (N,) step fault codes


def simulate_loop(model: Model, controller: str, plant: str, *, q0, qd0, c0, ref_idx, ref, tau,
                  gains, plant_params, rate: float, substeps: int, duration: float) -> Trajectory:
    """Run the compiled loop and return the recorded trajectory; raise on divergence/fault."""
    loop = importlib.import_module(f"ftsm_fast.generated.{model.name}.sim_loop")
    names = loop.CONTROLLERS
    if controller not in names:
        raise ValueError(f"unknown controller {controller!r} (known: {', '.join(names)})")
    dt = 1.0 / rate
    nsteps = int(round(duration * rate))
    m = model.m
    nref = len(ref_idx)
    n_diag = sum(size for _, size in model.controllers[controller]["diag"])
    rec = dict(t=np.zeros(nsteps), q=np.zeros((nsteps, m)), qd=np.zeros((nsteps, m)),
               q_ref=np.zeros((nsteps, nref)), u=np.zeros((nsteps, model.n)),
               diag=np.zeros((nsteps, n_diag)), cstate=np.zeros((nsteps, len(c0))),
               fault=np.zeros(nsteps, dtype=np.int64))
    x0 = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])
    x_end = x0.copy()
    count, reason = loop.run(
        names.index(controller), plant_code(plant), x0, np.asarray(c0, float),
        np.asarray(ref_idx, np.int64), np.ascontiguousarray(ref, float), np.asarray(tau, float),
        np.asarray(gains, float), model.params, np.asarray(plant_params, float), dt,
        int(substeps), nsteps, x_end, rec["t"], rec["q"], rec["qd"],
        rec["q_ref"], rec["u"], rec["diag"], rec["cstate"], rec["fault"])
    if reason == DIVERGED:
        q, qd = x_end[:m], x_end[m:]
        bad = [f"{name}{i + 1}" for name, v in (("q", q), ("qd", qd)) for i in range(m)
               if not abs(v[i]) < DIVERGENCE_LIMIT]
        raise SimulationError(
            f"simulation diverged at t = {count * dt:.6g} s: {', '.join(bad)} reached |x| >= "
            f"{DIVERGENCE_LIMIT:g} (q = {np.array2string(q, precision=4)}, "
            f"qd = {np.array2string(qd, precision=4)})")
    if reason == CONTROLLER_FAULT:
        k = count
        raise SimulationError(
            f"controller fault {int(rec['fault'][k])} at t = {k * dt:.6g} s "
            f"(1 non-finite input, 2 ill-conditioned M0, 3 non-finite output); "
            f"q = {np.array2string(rec['q'][k], precision=4)}")
    return Trajectory(**rec)
