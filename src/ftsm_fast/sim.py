"""Sampled-data closed loop: controller at a fixed rate with zero-order hold, plant integrated
between samples by RK4 substeps with the *plant's* parameters (which may differ from the
controller's nominal ones). The whole loop runs compiled, calling the generated kernels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ftsm_fast.loader import Model
from ftsm_fast.plants import make_plant

#: Codes of the loop's stop reason.
RUNNING, DONE, DIVERGED, CONTROLLER_FAULT = 0, 1, 2, 3
#: |q| or |q̇| beyond this is divergence, whatever the cause.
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
    settings: dict = field(default_factory=dict)


def _controller(kernels, name: str):
    """Uniform controller call ``ctrl(t, q, qd, c, qr, qdr, qddr, e0, g, p, dt, u, c_next, diag,
    fault)`` around a braked step (observer state c) or the free step (c = [ĥ1])."""
    step = getattr(kernels, name)

    @njit
    def ctrl(t, q, qd, c, qr, qdr, qddr, e0, gains, params, dt, u, c_next, diag, fault):
        step(t, q, qd, c, qr, qdr, qddr, e0, gains, params, dt, u, c_next, diag, fault)

    return ctrl


def _loop(ctrl, accel):
    @njit
    def reference(t, amp, omega, phase, offset, qr, qdr, qddr):
        for i in range(amp.shape[0]):
            arg = omega[i] * t + phase[i]
            qr[i] = amp[i] * np.sin(arg) + offset[i]
            qdr[i] = amp[i] * omega[i] * np.cos(arg)
            qddr[i] = -amp[i] * omega[i] * omega[i] * np.sin(arg)

    @njit
    def run(x0, c0, ref_idx, ref, tau, gains, cparams, pparams, dt, substeps, nsteps,
            work, x_end, rec_t, rec_q, rec_qd, rec_qr, rec_u, rec_diag, rec_c, rec_fault):
        m = x0.shape[0] // 2
        nref = ref.shape[1]
        x = x0.copy()
        c, c_next = c0.copy(), c0.copy()
        qr, qdr, qddr = np.zeros(nref), np.zeros(nref), np.zeros(nref)
        e0 = np.zeros(nref)
        u = np.zeros(rec_u.shape[1])
        diag = np.zeros(rec_diag.shape[1])
        fault = np.zeros(1, dtype=np.int64)
        k1, k2, k3, k4, xs = (np.zeros(2 * m), np.zeros(2 * m), np.zeros(2 * m),
                              np.zeros(2 * m), np.zeros(2 * m))
        h = dt / substeps
        # e(0) = q(0) − q_d(0) (eqs. 29, 54)
        reference(0.0, ref[0], ref[1], ref[2], ref[3], qr, qdr, qddr)
        for i in range(nref):
            e0[i] = x[ref_idx[i]] - qr[i]
        for k in range(nsteps):
            t = k * dt
            reference(t, ref[0], ref[1], ref[2], ref[3], qr, qdr, qddr)
            ctrl(t, x[:m], x[m:], c, qr, qdr, qddr, e0, gains, cparams, dt, u, c_next, diag,
                 fault)
            rec_t[k] = t
            rec_q[k], rec_qd[k], rec_qr[k] = x[:m], x[m:], qr
            rec_u[k], rec_diag[k], rec_c[k], rec_fault[k] = u, diag, c, fault[0]
            if fault[0] != 0:
                return k, CONTROLLER_FAULT
            c[:] = c_next
            for j in range(substeps):
                ts = t + j * h
                # τ1(t) = amp cos(ω t) + offset, at the RK4 stage times
                tau_a = tau[0] * np.cos(tau[1] * ts) + tau[2]
                tau_b = tau[0] * np.cos(tau[1] * (ts + 0.5 * h)) + tau[2]
                tau_c = tau[0] * np.cos(tau[1] * (ts + h)) + tau[2]
                k1[:m] = x[m:]
                accel(x[:m], x[m:], u, tau_a, pparams, k1[m:], work)
                xs[:] = x + 0.5 * h * k1
                k2[:m] = xs[m:]
                accel(xs[:m], xs[m:], u, tau_b, pparams, k2[m:], work)
                xs[:] = x + 0.5 * h * k2
                k3[:m] = xs[m:]
                accel(xs[:m], xs[m:], u, tau_b, pparams, k3[m:], work)
                xs[:] = x + h * k3
                k4[:m] = xs[m:]
                accel(xs[:m], xs[m:], u, tau_c, pparams, k4[m:], work)
                x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            x_end[:] = x
            for i in range(2 * m):
                if not (abs(x[i]) < DIVERGENCE_LIMIT):  # also catches NaN
                    return k + 1, DIVERGED
        return nsteps, DONE

    return run


_COMPILED: dict[tuple, object] = {}


def compiled_loop(model: Model, controller: str, plant: str):
    """The compiled loop for (model, controller kernel, plant), built once per process."""
    key = (model.name, controller, plant)
    if key not in _COMPILED:
        kernels = model.kernels
        accel, work_shape = make_plant(kernels, plant, model.m, model.active,
                                       model.param_names.index("f_s"),
                                       model.param_names.index("f_d"))
        _COMPILED[key] = (_loop(_controller(kernels, controller), accel), work_shape)
    return _COMPILED[key]


def simulate_loop(model: Model, controller: str, plant: str, *, q0, qd0, c0, ref_idx, ref, tau,
                  gains, plant_params, rate: float, substeps: int, duration: float) -> Trajectory:
    """Run the compiled loop and return the recorded trajectory; raise on divergence/fault."""
    run, work_shape = compiled_loop(model, controller, plant)
    dt = 1.0 / rate
    nsteps = int(round(duration * rate))
    m = model.m
    nref = len(ref_idx)
    n_diag = 5 * model.n if controller != "step_free" else 3 * m
    rec = dict(t=np.zeros(nsteps), q=np.zeros((nsteps, m)), qd=np.zeros((nsteps, m)),
               q_ref=np.zeros((nsteps, nref)), u=np.zeros((nsteps, model.n)),
               diag=np.zeros((nsteps, n_diag)), cstate=np.zeros((nsteps, len(c0))),
               fault=np.zeros(nsteps, dtype=np.int64))
    x0 = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])
    x_end = x0.copy()
    count, reason = run(x0, np.asarray(c0, float), np.asarray(ref_idx, np.int64),
                        np.ascontiguousarray(ref, float), np.asarray(tau, float),
                        np.asarray(gains, float), model.params, np.asarray(plant_params, float),
                        dt, int(substeps), nsteps, np.zeros(work_shape), x_end, rec["t"], rec["q"],
                        rec["qd"], rec["q_ref"], rec["u"], rec["diag"], rec["cstate"],
                        rec["fault"])
    if reason == DIVERGED:
        q, qd = x_end[:m], x_end[m:]
        bad = [f"{name}{i + 1}" for name, v in (("q", q), ("qd", qd)) for i in range(m)
               if not abs(v[i]) < DIVERGENCE_LIMIT]
        raise SimulationError(
            f"simulation diverged at t = {count * dt:.6g} s: {', '.join(bad)} left |x| < "
            f"{DIVERGENCE_LIMIT:g} (q = {np.array2string(q, precision=4)}, "
            f"qd = {np.array2string(qd, precision=4)})")
    if reason == CONTROLLER_FAULT:
        k = count
        raise SimulationError(
            f"controller fault {int(rec['fault'][k])} at t = {k * dt:.6g} s "
            f"(1 non-finite input, 2 ill-conditioned M0, 3 non-finite output); "
            f"q = {np.array2string(rec['q'][k], precision=4)}")
    return Trajectory(**rec)
