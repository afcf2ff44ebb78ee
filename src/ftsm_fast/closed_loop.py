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
    """Caller-owned outputs, one row per recorded control sample: row r holds sample r·every
    (``every`` = 1: every sample); a run that stops on a fault records its last sample too."""

    t: np.ndarray         # (N,)
    q: np.ndarray         # (N, m) measured at the sample
    qd: np.ndarray        # (N, m)
    q_ref: np.ndarray     # (N, R)
    u: np.ndarray         # (N, n) held over [t_k, t_k + dt)
    diag: np.ndarray      # (N, D)
    state: np.ndarray     # (N, S) controller state at the sample
    fault: np.ndarray     # int64 (N,)
    x_end: np.ndarray     # (2m,): [q, q̇] where the run stopped
    every: int = 1        # record every ``every``-th sample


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


#: Layout of a run's metrics vector (``run(..., met)``): stop reason, samples done, last fault
#: code, then per tracked joint the RMS tracking error over the second half of the run
#: (t ≥ t_end / 2, as :func:`ftsm_fast.metrics.measure`), per active joint max |u| and the total
#: variation Σ|u_k − u_(k−1)|.
MET_REASON, MET_SAMPLES, MET_FAULT, MET_FIXED = 0, 1, 2, 3


def metrics_size(n_ref: int, n: int) -> int:
    """Length of the metrics vector of a run tracking ``n_ref`` joints with ``n`` torques."""
    return MET_FIXED + n_ref + 2 * n


@njit(cache=True)
def run(step, dyn, plant, control, x0, dt, substeps, rec, nsteps, met):
    """Sample k of ``nsteps``: measure, run the controller, hold u over [t_k, t_k + dt) while
    RK4 substeps integrate the plant with its own parameters; samples k with k % rec.every == 0
    are recorded into row k // rec.every, and ``met`` accumulates the run's metrics (layout
    above). Returns (samples done, stop reason).

    step = (controller kernel,); dyn = ((mass_matrix,), (bias,), (forward_dynamics,)). All
    scratch is allocated once here; the per-sample path creates no arrays or views.
    """
    ctrl = step[0]
    every = rec.every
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
    u_prev = np.zeros(rec.u.shape[1])
    diag = np.zeros(rec.diag.shape[1])
    fault = np.zeros(1, dtype=np.int64)
    h = dt / substeps
    # e(0) = q(0) − q_d(0) (eqs. 29, 54)
    reference(0.0, control.ref, qr, qdr, qddr)
    for i in range(nref):
        e0[i] = x0[control.ref_idx[i]] - qr[i]
    for i in range(met.shape[0]):
        met[i] = 0.0
    n_late = 0
    for k in range(nsteps):
        t = k * dt
        reference(t, control.ref, qr, qdr, qddr)
        ctrl(t, q, qd, c, qr, qdr, qddr, e0, control.gains, control.params, dt, u, c_next,
             diag, fault)
        met[MET_SAMPLES] = k + 1
        met[MET_FAULT] = fault[0]
        if 2 * k >= nsteps - 1:  # the second half: t_k >= t_end / 2
            n_late += 1
            for i in range(nref):
                e = q[control.ref_idx[i]] - qr[i]
                met[MET_FIXED + i] += e * e
        for a in range(n):
            met[MET_FIXED + nref + a] = max(met[MET_FIXED + nref + a], abs(u[a]))
            if k > 0:
                met[MET_FIXED + nref + n + a] += abs(u[a] - u_prev[a])
            u_prev[a] = u[a]
        if k % every == 0 or fault[0] != 0:
            r = k // every
            rec.t[r] = t
            rec.q[r, :] = q
            rec.qd[r, :] = qd
            rec.q_ref[r, :] = qr
            rec.u[r, :] = u
            rec.diag[r, :] = diag
            rec.state[r, :] = c
            rec.fault[r] = fault[0]
        if fault[0] != 0:
            _finish(met, n_late, nref, CONTROLLER_FAULT)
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
                _finish(met, n_late, nref, DIVERGED)
                return k + 1, DIVERGED
    _finish(met, n_late, nref, DONE)
    return nsteps, DONE


@njit(cache=True)
def _finish(met, n_late, nref, reason):
    """Mean squares → RMS (NaN when the run stopped before its second half), stop reason."""
    met[MET_REASON] = reason
    for i in range(nref):
        met[MET_FIXED + i] = np.sqrt(met[MET_FIXED + i] / n_late) if n_late else np.nan


@njit(cache=True, nogil=True)
def run_many(step, dyn, plant, control, x0s, plant_params, dt, substeps, nsteps, n_diag, mets,
             start, stop):
    """Runs r = start…stop−1 of :func:`run`, run r from state ``x0s[r]`` with the plant's
    parameters ``plant_params[r]``; nothing is recorded but each run's metrics ``mets[r]``.
    Without the GIL, so threads run chunks of a batch on all cores (Numba's prange cannot take
    the kernels, first-class functions, into its parallel region)."""
    m = x0s.shape[1] // 2
    rec = Recording(np.zeros(1), np.zeros((1, m)), np.zeros((1, m)),
                    np.zeros((1, control.ref.shape[1])), np.zeros((1, plant.active.shape[0])),
                    np.zeros((1, n_diag)), np.zeros((1, control.state0.shape[0])),
                    np.zeros(1, dtype=np.int64), np.zeros(2 * m), nsteps)
    for r in range(start, stop):
        mine = Plant(plant.kind, plant.active, plant_params[r], plant.tau, plant.i_fs,
                     plant.i_fd)
        run(step, dyn, mine, control, x0s[r], dt, substeps, rec, nsteps, mets[r])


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
             dt: float, substeps: int, rec: Recording, nsteps: int,
             met: np.ndarray) -> tuple[int, int]:
    """:func:`run` with the kernels of ``model`` (first-class functions are experimental in
    Numba, stable in the version range we pin; the warning is silenced here only)."""
    step, dyn = kernels_for(model, controller)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return run(step, dyn, plant, control, x0, dt, substeps, rec, nsteps, met)


def run_batch_loop(model, controller: str, plant: Plant, control: Control, x0s: np.ndarray,
                   plant_params: np.ndarray, dt: float, substeps: int, nsteps: int,
                   mets: np.ndarray, threads: int) -> None:
    """:func:`run_many` with the kernels of ``model``, the runs split into ``threads``
    contiguous chunks run by as many threads (each chunk one compiled call)."""
    from concurrent.futures import ThreadPoolExecutor

    step, dyn = kernels_for(model, controller)
    n_diag = sum(size for _, size in model.controllers[controller]["diag"])
    runs = x0s.shape[0]
    bounds = np.linspace(0, runs, min(threads, runs) + 1).astype(int)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        # compile (or load from cache) once, before threads race for it
        run_many(step, dyn, plant, control, x0s, plant_params, dt, substeps, nsteps, n_diag,
                 mets, 0, 0)
        with ThreadPoolExecutor(len(bounds) - 1) as pool:
            list(pool.map(lambda ab: run_many(step, dyn, plant, control, x0s, plant_params, dt,
                                              substeps, nsteps, n_diag, mets, ab[0], ab[1]),
                          zip(bounds[:-1], bounds[1:], strict=True)))
