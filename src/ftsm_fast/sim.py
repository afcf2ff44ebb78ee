"""Sampled-data closed loop from Python: controller at a fixed rate with zero-order hold, plant
integrated between samples by RK4 substeps with the *plant's* parameters (which may differ from
the controller's nominal ones). The loop itself is compiled (:mod:`ftsm_fast.closed_loop`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftsm_fast.closed_loop import (
    CONTROLLER_FAULT,
    DIVERGED,
    DIVERGENCE_LIMIT,
    Control,
    Plant,
    Recording,
    plant_code,
    run_loop,
)
from ftsm_fast.loader import Model
from ftsm_fast.scenarios import sample_count


class SimulationError(RuntimeError):
    """The simulation stopped: non-finite or diverging state, or a controller fault."""


@dataclass
class Trajectory:
    """Recorded samples of one run. Row k is the controller sample at ``t[k]``.

    ``diag`` and ``state`` hold the controller's diagnostics and state in the layout of
    ``model.controllers[controller]["diag"]`` / ``["state"]``; :meth:`block` reads one by name.
    """

    t: np.ndarray          # (N,)
    q: np.ndarray          # (N, m) measured at the sample
    qd: np.ndarray         # (N, m)
    q_ref: np.ndarray      # (N, R): the tracked joints' references
    u: np.ndarray          # (N, n) held over [t_k, t_k + T)
    diag: np.ndarray       # (N, D)
    state: np.ndarray      # (N, S)
    fault: np.ndarray      # (N,) step fault codes
    diag_layout: tuple[tuple[str, int], ...] = ()

    def block(self, name: str) -> np.ndarray:
        """Diagnostics block ``name`` (e.g. ``"sigma"``): shape (N, size)."""
        start = 0
        for block, size in self.diag_layout:
            if block == name:
                return self.diag[:, start:start + size]
            start += size
        raise KeyError(f"no diagnostics block {name!r} (blocks: "
                       f"{', '.join(b for b, _ in self.diag_layout)})")


def fault_legend(model: Model) -> str:
    """"0 ok, 1 non-finite input, …": the fault codes of the model's manifest."""
    return ", ".join(f"{code} {f['meaning']}" for code, f in model.manifest["faults"].items())


def simulate_loop(model: Model, controller: str, plant: str, *, q0, qd0, c0, ref_idx, ref, tau,
                  gains, plant_params, rate: float, substeps: int, duration: float) -> Trajectory:
    """Run the compiled loop and return the recorded trajectory; raise on divergence/fault.

    Parameters
    ----------
    model : Model
        The controller's model (its parameters are the controller's).
    controller : str
        A step kernel of ``model.controllers``.
    plant : str
        One of :data:`ftsm_fast.closed_loop.PLANTS`.
    q0, qd0 : array, shape (m,)
    c0 : array, shape (S,)
        Initial controller state (``model.controllers[controller]["state"]``).
    ref_idx : array of int, shape (R,)
        The tracked joints; ``ref`` : array, shape (4, R): amp, ω, phase, offset of each q_d.
    tau : array, shape (3,)
        τ1(t) = tau[0] cos(tau[1] t) + tau[2].
    gains : array, shape (G,); plant_params : array, shape (P,)
    rate, substeps, duration
        Controller rate (Hz), RK4 steps per sample, seconds (validated by the caller).
    """
    entry = model.controllers.get(controller)
    if entry is None:
        raise ValueError(f"unknown controller {controller!r} (known: "
                         f"{', '.join(model.controllers)})")
    dt = 1.0 / rate
    nsteps = sample_count(duration, rate)
    m = model.m
    layout = tuple((name, size) for name, size in entry["diag"])
    n_diag = sum(size for _, size in layout)
    rec = Recording(t=np.zeros(nsteps), q=np.zeros((nsteps, m)), qd=np.zeros((nsteps, m)),
                    q_ref=np.zeros((nsteps, len(ref_idx))), u=np.zeros((nsteps, model.n)),
                    diag=np.zeros((nsteps, n_diag)), state=np.zeros((nsteps, len(c0))),
                    fault=np.zeros(nsteps, dtype=np.int64), x_end=np.zeros(2 * m))
    names = model.param_names
    plant_setup = Plant(plant_code(plant), np.asarray(model.active, np.int64),
                        np.ascontiguousarray(plant_params, float),
                        np.ascontiguousarray(tau, float), names.index("f_s"), names.index("f_d"))
    control = Control(model.params, np.ascontiguousarray(gains, float),
                      np.ascontiguousarray(c0, float), np.asarray(ref_idx, np.int64),
                      np.ascontiguousarray(ref, float))
    x0 = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])
    count, reason = run_loop(model, controller, plant_setup, control, x0, dt, int(substeps), rec)
    if reason == DIVERGED:
        q, qd = rec.x_end[:m], rec.x_end[m:]
        bad = [f"{name}{i + 1}" for name, v in (("q", q), ("qd", qd)) for i in range(m)
               if not abs(v[i]) < DIVERGENCE_LIMIT]
        raise SimulationError(
            f"simulation diverged at t = {count * dt:.6g} s: {', '.join(bad)} reached |x| >= "
            f"{DIVERGENCE_LIMIT:g} (q = {np.array2string(q, precision=4)}, "
            f"qd = {np.array2string(qd, precision=4)})")
    if reason == CONTROLLER_FAULT:
        k = count
        raise SimulationError(
            f"controller fault {int(rec.fault[k])} at t = {k * dt:.6g} s ({fault_legend(model)});"
            f" q = {np.array2string(rec.q[k], precision=4)}")
    return Trajectory(rec.t, rec.q, rec.qd, rec.q_ref, rec.u, rec.diag, rec.state, rec.fault,
                      layout)
