"""The compiled sampled-data closed loop: plants, reference, RK4 and zero-order hold.

One loop serves every model. The generated kernels arrive as Numba first-class functions
(each wrapped in a 1-tuple, which Numba types by signature alone), so the loop is compiled and
cached once, not per model, and it reaches generated code only through the
:class:`~ftsm_fast.loader.Model` the caller loaded.

Plants (the joint accelerations for the active torques u_a held by the zero-order hold):

* ``paper``  — eqs. 88–91 as the paper simulates them: q̈ = B⁻¹([u_a, 0] − n(q, [q̇_a, 0]) −
  friction − τ1 1) with the passive joint held (q̈_p = 0) and the brake's reaction torque ignored,
  exactly as eqs. 88–91 do; friction f_d q̇ + f_s sgn(q̇) (eq. 69; eq. 90 prints sign(q)).
* ``locked`` — a physically locked brake: joint p is rigid, its torque the constraint reaction, so
  B_aa q̈_a + n_a(q, [q̇_a, 0]) + friction_a + τ1 = u_a. The paper's M0 in the controller then
  differs from the plant (B_aa⁻¹ ≠ M0): the mismatch is a disturbance.
* ``free``   — no brake: the passive joint moves, u_p = 0: q̈ = B⁻¹(u − n − friction − τ1 1).
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from ftsm_fast.numba_cache import ensure_cache_for

ensure_cache_for(__file__)

PLANTS = ("paper", "locked", "free")
PAPER, LOCKED, FREE = range(3)
#: Stop reasons of :func:`run`.
DONE, DIVERGED, CONTROLLER_FAULT = 1, 2, 3
#: |q| or |q̇| beyond this is divergence, whatever the cause.
DIVERGENCE_LIMIT = 1e6


class Plant(NamedTuple):
    """The simulated arm: plant model, its own parameters and the load τ1."""

    kind: int             # index into PLANTS
    active: np.ndarray    # int64 (n,): actuated joints
    params: np.ndarray    # (P,): the plant's parameters (may differ from the controller's)
    tau: np.ndarray       # (3,): τ1(t) = tau[0] cos(tau[1] t) + tau[2] on every joint
    i_fs: int             # index of f_s in params
    i_fd: int             # index of f_d in params


class Control(NamedTuple):
    """The controller: its parameters, gains, initial state and the reference it tracks."""

    params: np.ndarray    # (P,): the controller's (nominal) parameters
    gains: np.ndarray     # (G,)
    state0: np.ndarray    # (S,): initial controller state
    ref_idx: np.ndarray   # int64 (R,): tracked joints
    ref: np.ndarray       # (4, R): rows amp, ω, phase, offset of q_d = amp sin(ω t + phase) + off


class Recording(NamedTuple):
    """Caller-owned outputs, one row per control sample (row k at t_k)."""

    t: np.ndarray         # (N,)
    q: np.ndarray         # (N, m) measured at the sample
    qd: np.ndarray        # (N, m)
    q_ref: np.ndarray     # (N, R)
    u: np.ndarray         # (N, n) held over [t_k, t_k + dt)
    diag: np.ndarray      # (N, D)
    state: np.ndarray     # (N, S) controller state at the sample
    fault: np.ndarray     # int64 (N,)
    x_end: np.ndarray     # (2m,): [q, q̇] where the run stopped


@njit(cache=True)
def solve_spd_inplace(A, b, k):
    """Solve the leading k×k SPD block A x = b in place (Cholesky; b becomes x). No allocation."""
    for j in range(k):
        d = A[j, j]
        for p in range(j):
            d -= A[j, p] * A[j, p]
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, k):
            v = A[i, j]
            for p in range(j):
                v -= A[i, p] * A[j, p]
            A[i, j] = v / d
    for i in range(k):
        v = b[i]
        for p in range(i):
            v -= A[i, p] * b[p]
        b[i] = v / A[i, i]
    for i in range(k - 1, -1, -1):
        v = b[i]
        for p in range(i + 1, k):
            v -= A[p, i] * b[p]
        b[i] = v / A[i, i]


@njit(cache=True)
def reference(t, ref, qr, qdr, qddr):
    """q_d = amp sin(ω t + phase) + offset, q̇_d and q̈_d at t: the one definition of every
    scenario's reference (ref: (4, R), rows amp, ω, phase, offset; outputs (R,))."""
    for i in range(ref.shape[1]):
        arg = ref[1, i] * t + ref[2, i]
        s = np.sin(arg)
        qr[i] = ref[0, i] * s + ref[3, i]
        qdr[i] = ref[0, i] * ref[1, i] * np.cos(arg)
        qddr[i] = -ref[0, i] * ref[1, i] * ref[1, i] * s


@njit(cache=True)
def load(tau, t):
    """τ1(t) = tau[0] cos(tau[1] t) + tau[2]."""
    return tau[0] * np.cos(tau[1] * t) + tau[2]


@njit(cache=True)
def accel(dyn, plant, is_active, q, qd, u_a, tau1, qdd, work):
    """Joint accelerations (m) of ``plant`` for the held active torques u_a (n).

    dyn = ((mass_matrix,), (bias,), (forward_dynamics,)); work = (torque, qd_used, bflat, nb,
    baa, rhs) is caller-owned scratch.
    """
    mass_matrix, bias, forward_dynamics = dyn[0][0], dyn[1][0], dyn[2][0]
    torque, qd_used, bflat, nb, baa, rhs = work
    active, params = plant.active, plant.params
    m, n = q.shape[0], active.shape[0]
    fs, fd = params[plant.i_fs], params[plant.i_fd]
    for i in range(m):
        qd_used[i] = qd[i] if (plant.kind == FREE or is_active[i]) else 0.0
        # friction f_d q̇ + f_s sgn(q̇) and the load τ1 on every joint (eq. 69), moved right
        torque[i] = -(fd * qd_used[i] + fs * np.sign(qd_used[i]) + tau1)
    for j in range(n):
        torque[active[j]] += u_a[j]
    if plant.kind == LOCKED:
        mass_matrix(q, params, bflat)
        bias(q, qd_used, params, nb)
        for a in range(n):
            rhs[a] = torque[active[a]] - nb[active[a]]
            for b in range(n):
                baa[a, b] = bflat[active[a] * m + active[b]]
        solve_spd_inplace(baa, rhs, n)
        for i in range(m):
            qdd[i] = 0.0
        for a in range(n):
            qdd[active[a]] = rhs[a]
        return
    forward_dynamics(q, qd_used, torque, params, qdd)
    if plant.kind == PAPER:
        for i in range(m):
            if not is_active[i]:
                qdd[i] = 0.0


@njit(cache=True)
def run(step, dyn, plant, control, x0, dt, substeps, rec):
    """Sample k: measure, run the controller, hold u over [t_k, t_k + dt) while RK4 substeps
    integrate the plant with its own parameters. Returns (samples done, stop reason).

    step = (controller kernel,); dyn = ((mass_matrix,), (bias,), (forward_dynamics,)). All
    scratch is allocated once here; the per-sample path creates no arrays or views.
    """
    ctrl = step[0]
    nsteps = rec.t.shape[0]
    m = x0.shape[0] // 2
    n = plant.active.shape[0]
    nref = control.ref.shape[1]
    is_active = np.zeros(m, dtype=np.bool_)
    for j in range(n):
        is_active[plant.active[j]] = True
    q, qd = x0[:m].copy(), x0[m:].copy()
    qs, qds = np.zeros(m), np.zeros(m)
    # RK4 stages: velocity parts kq*, acceleration parts ka*
    kq1, kq2, kq3, kq4 = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
    ka1, ka2, ka3, ka4 = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
    work = (np.zeros(m), np.zeros(m), np.zeros(m * m), np.zeros(m), np.zeros((n, n)),
            np.zeros(n))
    c = control.state0.copy()
    c_next = control.state0.copy()
    qr, qdr, qddr, e0 = np.zeros(nref), np.zeros(nref), np.zeros(nref), np.zeros(nref)
    u = np.zeros(rec.u.shape[1])
    diag = np.zeros(rec.diag.shape[1])
    fault = np.zeros(1, dtype=np.int64)
    h = dt / substeps
    # e(0) = q(0) − q_d(0) (eqs. 29, 54)
    reference(0.0, control.ref, qr, qdr, qddr)
    for i in range(nref):
        e0[i] = x0[control.ref_idx[i]] - qr[i]
    for k in range(nsteps):
        t = k * dt
        reference(t, control.ref, qr, qdr, qddr)
        ctrl(t, q, qd, c, qr, qdr, qddr, e0, control.gains, control.params, dt, u, c_next,
             diag, fault)
        rec.t[k] = t
        rec.q[k, :] = q
        rec.qd[k, :] = qd
        rec.q_ref[k, :] = qr
        rec.u[k, :] = u
        rec.diag[k, :] = diag
        rec.state[k, :] = c
        rec.fault[k] = fault[0]
        if fault[0] != 0:
            return k, CONTROLLER_FAULT
        c[:] = c_next
        for j in range(substeps):
            ts = t + j * h
            # τ1 at the RK4 stage times
            tau_a, tau_b = load(plant.tau, ts), load(plant.tau, ts + 0.5 * h)
            tau_c = load(plant.tau, ts + h)
            kq1[:] = qd
            accel(dyn, plant, is_active, q, qd, u, tau_a, ka1, work)
            for i in range(m):
                qs[i] = q[i] + 0.5 * h * kq1[i]
                qds[i] = qd[i] + 0.5 * h * ka1[i]
            kq2[:] = qds
            accel(dyn, plant, is_active, qs, qds, u, tau_b, ka2, work)
            for i in range(m):
                qs[i] = q[i] + 0.5 * h * kq2[i]
                qds[i] = qd[i] + 0.5 * h * ka2[i]
            kq3[:] = qds
            accel(dyn, plant, is_active, qs, qds, u, tau_b, ka3, work)
            for i in range(m):
                qs[i] = q[i] + h * kq3[i]
                qds[i] = qd[i] + h * ka3[i]
            kq4[:] = qds
            accel(dyn, plant, is_active, qs, qds, u, tau_c, ka4, work)
            for i in range(m):
                q[i] += h / 6.0 * (kq1[i] + 2.0 * kq2[i] + 2.0 * kq3[i] + kq4[i])
                qd[i] += h / 6.0 * (ka1[i] + 2.0 * ka2[i] + 2.0 * ka3[i] + ka4[i])
        for i in range(m):
            rec.x_end[i] = q[i]
            rec.x_end[m + i] = qd[i]
        for i in range(2 * m):
            if not (abs(rec.x_end[i]) < DIVERGENCE_LIMIT):  # also catches NaN
                return k + 1, DIVERGED
    return nsteps, DONE


def plant_code(kind: str) -> int:
    """Integer code of a plant name."""
    if kind not in PLANTS:
        raise ValueError(f"unknown plant {kind!r} (known: {', '.join(PLANTS)})")
    return PLANTS.index(kind)


def kernels_for(model, controller: str):
    """(step, dyn): the kernels :func:`run` calls, as Numba first-class functions."""
    k = model.kernels
    return (getattr(k, controller),), ((k.mass_matrix,), (k.bias,), (k.forward_dynamics,))


def run_loop(model, controller: str, plant: Plant, control: Control, x0: np.ndarray,
             dt: float, substeps: int, rec: Recording) -> tuple[int, int]:
    """:func:`run` with the kernels of ``model`` (first-class functions are experimental in
    Numba, stable in the version range we pin; the warning is silenced here only)."""
    step, dyn = kernels_for(model, controller)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return run(step, dyn, plant, control, x0, dt, substeps, rec)
