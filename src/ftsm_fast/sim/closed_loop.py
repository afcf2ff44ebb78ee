"""The compiled sampled-data closed loop: plants, reference, RK4 and zero-order hold.

One loop serves every model. The generated kernels arrive as Numba first-class functions
(each wrapped in a 1-tuple, which Numba types by signature alone), so the loop is compiled and
cached once, not per model, and it reaches generated code only through the
:class:`~ftsm_fast.core.loader.Model` the caller loaded.

Plants (the joint accelerations for the active torques u_a held by the zero-order hold):

* ``paper``  — eqs. 88–91 as the paper simulates them: q̈ = B⁻¹([u_a, 0] − n(q, [q̇_a, 0]) −
  friction − τ1 1) with the passive joint held (q̈_p = 0) and the brake's reaction torque ignored,
  exactly as eqs. 88–91 do; friction f_d q̇ + f_s sgn(q̇) (eq. 69; eq. 90 prints sign(q)).
* ``locked`` — a physically locked brake: joint p is rigid, its torque the constraint reaction, so
  B_aa q̈_a + n_a(q, [q̇_a, 0]) + friction_a + τ1 = u_a. The paper's M0 in the controller then
  differs from the plant (B_aa⁻¹ ≠ M0): the mismatch is a disturbance.
* ``free``   — no brake: the passive joint moves, u_p = 0: q̈ = B⁻¹(u − n − friction − τ1 1).

A plant may add per-joint friction b_i q̇_i + cf_i atan(100 q̇_i) (``Plant.joint_friction``:
the law of DFKI's double pendulum, :mod:`ftsm_fast.realaigym`) to the paper's global one.

Between plant and controller sit the realism options of :class:`Realism` (all off by default, so
the ideal loop is unchanged): sensor noise, encoder quantisation, a measurement delay, q̇ by
backward difference, torque saturation and a first-order actuator lag.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.core.progress import announced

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
    #: (m, 2) per joint i the b_i, cf_i of a further friction b q̇ + cf atan(100 q̇) (DFKI's
    #: double-pendulum law; either sign); 0 rows: none
    joint_friction: np.ndarray = np.zeros((0, 2))


class Control(NamedTuple):
    """The controller: its parameters, gains, initial state and the reference it tracks."""

    params: np.ndarray    # (P,): the controller's (nominal) parameters
    gains: np.ndarray     # (G,)
    state0: np.ndarray    # (S,): initial controller state
    ref_idx: np.ndarray   # int64 (R,): tracked joints
    ref: np.ndarray       # (4, R): rows amp, ω, phase, offset of q_d = amp sin(ω t + phase) + off
    #: (K, 1 + 3R): a sampled reference (columns t, q_d, q̇_d, q̈_d) used instead of ``ref``
    #: when K > 0 (:func:`sampled_at`)
    samples: np.ndarray = np.zeros((0, 1))


class Realism(NamedTuple):
    """What separates the loop from the ideal one (every field at its "off" value: ideal).

    At sample k the controller sees y = (ỹ_q, ỹ_q̇) measured d = ``delay`` samples earlier:
    ỹ_q = Δ round((q + σ_q ν) / Δ) (Δ = ``quantum``, 0: no quantisation), and either
    ỹ_q̇ = q̇ + σ_q̇ ν (``velocity`` 0) or the backward difference (ỹ_q,k − ỹ_q,k−1) / dt
    (``velocity`` 1; at k = 0 the known initial q̇), ν standard normal draws of Numba's generator,
    seeded with ``seed`` when the run starts. The commanded torque is saturated at
    ±``u_limit`` and passed through a first-order lag of time constant ``lag`` (s) sampled
    exactly at the controller rate, u_k = u_(k−1) + (1 − e^(−dt/lag)) (sat(u_cmd) − u_(k−1)),
    u_(−1) = 0; that torque is held over the sample.
    """

    u_limit: np.ndarray   # (m,): |u| <= u_limit per joint (inf: none)
    lag: float            # actuator time constant, s (0: none)
    noise: np.ndarray     # (2,): σ of the noise on q (rad) and on q̇ (rad/s)
    quantum: float        # encoder resolution, rad (0: none)
    delay: int            # measurement delay, samples (0: none)
    velocity: int         # 0: q̇ measured directly, 1: backward difference of the measured q
    seed: int             # seed of the noise generator (per run)


def ideal(m: int) -> Realism:
    """The ideal loop's :class:`Realism` for an arm of m joints (every option off)."""
    return Realism(np.full(m, np.inf), 0.0, np.zeros(2), 0.0, 0, 0, 0)


class Failure(NamedTuple):
    """An actuator failure mid-run: before sample ``k_fail`` every joint is driven (``plant``,
    kind free, every joint active) by the fully actuated law (``control``, kernel ``step[1]``);
    from sample ``k_fail`` on the passive joints of the run's plant give no torque, and with
    ``brake`` their brakes lock them (q̇_p := 0 at that sample, the locked plant from then on);
    from sample ``k_switch`` (after the detection delay) the run's own controller takes over,
    its e(0), time origin and observer state z(0) = q̇_a + δ(0) taken at that sample. Without a
    failure k_fail = k_switch = 0 (the run's plant and controller from the start)."""

    k_fail: int
    k_switch: int
    brake: bool
    plant: Plant          # the arm before the failure
    control: Control      # the fully actuated law's gains, state, reference (every joint)
    n_diag: int           # the length of the fully actuated law's diagnostics (its manifest's)


class Recording(NamedTuple):
    """Caller-owned outputs, one row per recorded control sample: row r holds sample r·every
    (``every`` = 1: every sample); a run that stops on a fault records its last sample too."""

    t: np.ndarray         # (N,)
    q: np.ndarray         # (N, m) the plant's q at the sample
    qd: np.ndarray        # (N, m)
    y: np.ndarray         # (N, 2m): [q, q̇] as the controller saw them (Realism)
    q_ref: np.ndarray     # (N, R)
    u_cmd: np.ndarray     # (N, n) the controller's torque
    u: np.ndarray         # (N, n) the actuators' torque, held over [t_k, t_k + dt)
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
        qr[i], qdr[i], qddr[i] = reference_at(ref[0, i], ref[1, i], ref[2, i], ref[3, i], t)


@njit(cache=True)
def reference_at(amp, omega, phase, offset, t):
    """(q_d, q̇_d, q̈_d) of one joint at t (scalars: what the loop calls, see :func:`run`)."""
    arg = omega * t + phase
    s = np.sin(arg)
    return amp * s + offset, amp * omega * np.cos(arg), -amp * omega * omega * s


@njit(cache=True)
def sampled_at(samples, j, t, qr, qdr, qddr):
    """(q_d, q̇_d, q̈_d) at t of a sampled reference (``samples`` (K, 1 + 3R), columns t, q_d,
    q̇_d, q̈_d), linear between samples; before the first and after the last, q_d is held at
    rest there (q̇_d = q̈_d = 0); ``j`` is where the last call found t (the loop's time only
    increases: a cursor, no search). Returns the new j."""
    K = samples.shape[0]
    R = qr.shape[0]
    while j < K - 2 and samples[j + 1, 0] <= t:
        j += 1
    t0, t1 = samples[j, 0], samples[j + 1, 0]
    w = 0.0 if t <= t0 else 1.0 if t >= t1 else (t - t0) / (t1 - t0)
    outside = t < t0 or t > t1
    for i in range(R):
        for b in range(3):
            a = samples[j, 1 + b * R + i]
            v = a + w * (samples[j + 1, 1 + b * R + i] - a)
            if outside and b > 0:
                v = 0.0
            if b == 0:
                qr[i] = v
            elif b == 1:
                qdr[i] = v
            else:
                qddr[i] = v
    return j


@njit(cache=True)
def load(tau, t):
    """τ1(t) = tau[0] cos(tau[1] t) + tau[2]."""
    return load_at(tau[0], tau[1], tau[2], t)


@njit(cache=True)
def load_at(amp, omega, offset, t):
    """τ1(t) = amp cos(ω t) + offset (scalars: what the loop calls, see :func:`run`)."""
    return amp * np.cos(omega * t) + offset


#: Layout of a run's metrics vector (``run(..., met)``): stop reason, samples done, last fault
#: code, the settling time (the time from which max_i |e_i| stays below ``settle_tol`` to the end;
#: NaN when it is still above at the last sample), then per tracked joint the RMS tracking error
#: over the second half of the run (t ≥ t_end / 2, as :func:`ftsm_fast.sim.metrics.measure`), per
#: active joint max |u| and the total variation Σ|u_k − u_(k−1)| of the actuators' torque.
MET_REASON, MET_SAMPLES, MET_FAULT, MET_T_SETTLE, MET_FIXED = 0, 1, 2, 3, 4


def metrics_size(n_ref: int, n: int) -> int:
    """Length of the metrics vector of a run tracking ``n_ref`` joints with ``n`` torques."""
    return MET_FIXED + n_ref + 2 * n


@njit(cache=True)
def sense(real, k, q, qd, dt, ybuf):
    """Write the measurement of sample k into row k % (delay + 1) of ybuf ((delay + 1, 2m)) and
    return the row the controller reads now: sample max(k − delay, 0) (:class:`Realism`)."""
    m = q.shape[0]
    rows = ybuf.shape[0]
    row, prev = k % rows, (k - 1) % rows
    for i in range(m):
        y = q[i]
        if real.noise[0] > 0.0:
            y += real.noise[0] * np.random.standard_normal()
        if real.quantum > 0.0:
            y = real.quantum * np.round(y / real.quantum)
        if real.velocity == 1:
            # the previous sample's measured q is still in ybuf[prev] (rows >= 2 then)
            yd = qd[i] if k == 0 else (y - ybuf[prev, i]) / dt
        else:
            yd = qd[i]
            if real.noise[1] > 0.0:
                yd += real.noise[1] * np.random.standard_normal()
        ybuf[row, i] = y
        ybuf[row, m + i] = yd
    return max(k - real.delay, 0) % rows


@njit(cache=True)
def run(step, dyn, plant, control, real, fail, x0, dt, substeps, rec, nsteps, met, settle_tol):
    """Sample k of ``nsteps``: measure (``real``: noise, quantisation, delay), run the
    controller, saturate and lag its torque, hold it over [t_k, t_k + dt) while RK4 substeps
    integrate the plant with its own parameters; samples k with k % rec.every == 0 are recorded
    into row k // rec.every, and ``met`` accumulates the run's metrics (layout above). With a
    failure (``fail``, :class:`Failure`), the fully actuated arm and law come first. Returns
    (samples done, stop reason).

    step = (controller kernel, fully actuated kernel (any step kernel without a failure)) and
    dyn = ((mass_matrix,), (bias,), (forward_dynamics,), (lumped,), size of the lumped vector):
    the lumped twins (:mod:`codegen.lumping`), so the plant's and the controller's parameter
    vectors are each lumped once, when the run starts. All scratch is allocated once here; the
    per-sample path creates no arrays or views.

    Plant (the joint accelerations for the torques held): friction f_d q̇ + f_s sgn(q̇) and the
    load τ1 on every joint (eq. 69) with q̇_p := 0 for a held or locked joint, then q̈ =
    B⁻¹(torque − n) (``paper``: q̈_p := 0), or for ``locked`` B_aa q̈_a = (torque − n)_a.
    Written out here, not in helpers: every array that reaches a Numba helper or is read from a
    tuple inside the loop costs a reference-count round trip (~10–17 ns each, measured), which
    was two thirds of the plant's time; the arrays are therefore taken out of the tuples once.

    ``rec.u``, ``rec.u_cmd`` and the metrics hold the torques of the run's plant's active
    joints; ``rec.diag`` and ``rec.state`` the run's controller's (before it takes over: zero
    diagnostics, its initial state).
    """
    ctrl, ctrl_full = step[0], step[1]
    mass_matrix, bias, forward_dynamics, lump = dyn[0][0], dyn[1][0], dyn[2][0], dyn[3][0]
    n_lumped = dyn[4]
    every = rec.every
    m = x0.shape[0] // 2
    # the run's plant and the arm before a failure (kind free, every joint driven)
    active, params, kind = plant.active, plant.params, plant.kind
    n = active.shape[0]
    fs, fdc = params[plant.i_fs], params[plant.i_fd]
    jf, jf_b = plant.joint_friction, fail.plant.joint_friction
    tau_amp, tau_w, tau_off = plant.tau[0], plant.tau[1], plant.tau[2]
    params_b = fail.plant.params
    fs_b, fdc_b = params_b[fail.plant.i_fs], params_b[fail.plant.i_fd]
    # the lumped vectors of the plant (after and before a failure) and of both laws
    lumped, lumped_b = np.zeros(n_lumped), np.zeros(n_lumped)
    lump(params, lumped)
    lump(params_b, lumped_b)
    tau_amp_b, tau_w_b, tau_off_b = fail.plant.tau[0], fail.plant.tau[1], fail.plant.tau[2]
    # the controller
    gains, params_c, ref, ref_idx, state0 = control.gains, control.params, control.ref, \
        control.ref_idx, control.state0
    samples = control.samples
    sampled = samples.shape[0] > 1
    cursor = 0
    nref = ref.shape[1]
    full = fail.control
    gains_f, ref_f, ref_idx_f = full.gains, full.ref, full.ref_idx
    lumped_c, lumped_f = np.zeros(n_lumped), np.zeros(n_lumped)
    lump(params_c, lumped_c)
    lump(full.params, lumped_f)
    u_limit = real.u_limit
    rec_t, rec_q, rec_qd, rec_y, rec_q_ref = rec.t, rec.q, rec.qd, rec.y, rec.q_ref
    rec_u_cmd, rec_u, rec_diag, rec_state, rec_fault = rec.u_cmd, rec.u, rec.diag, rec.state, \
        rec.fault
    x_end = rec.x_end
    k_fail, k_switch = fail.k_fail, fail.k_switch
    is_active = np.zeros(m, dtype=np.bool_)
    for j in range(n):
        is_active[active[j]] = True
    q, qd = x0[:m].copy(), x0[m:].copy()
    # RK4 stage inputs (qs, qds), derivatives kq[s] = q̇ and ka[s] = q̈ of stage s
    qs, qds = np.zeros(m), np.zeros(m)
    kq, ka = np.zeros((4, m)), np.zeros((4, m))
    torque, qd_used, acc = np.zeros(m), np.zeros(m), np.zeros(m)
    bflat, nb, baa, rhs = np.zeros(m * m), np.zeros(m), np.zeros((n, n)), np.zeros(n)
    # measurements of the last delay + 1 samples (two at least: the backward difference)
    ybuf = np.zeros((max(real.delay + 1, 2), 2 * m))
    yq, yqd = np.zeros(m), np.zeros(m)
    c = state0.copy()
    c_next = state0.copy()
    qr, qdr, qddr, e0 = np.zeros(nref), np.zeros(nref), np.zeros(nref), np.zeros(nref)
    # the fully actuated law (used before k_switch only)
    c_full, c_full_next = full.state0.copy(), full.state0.copy()
    nfull = ref_f.shape[1]
    qr_f, qdr_f, qddr_f, e0_f = np.zeros(nfull), np.zeros(nfull), np.zeros(nfull), \
        np.zeros(nfull)
    u_full = np.zeros(nfull)
    diag_full = np.zeros(fail.n_diag)
    u_ctrl = np.zeros(n)
    cmd = np.zeros(m)        # commanded torque per joint
    u_joint = np.zeros(m)    # actuators' torque per joint (after limit and lag)
    u = np.zeros(n)          # the active joints' torques, held over the sample
    u_prev = np.zeros(n)
    diag = np.zeros(rec_diag.shape[1])
    fault = np.zeros(1, dtype=np.int64)
    h = dt / substeps
    lag_gain = 1.0 - np.exp(-dt / real.lag) if real.lag > 0.0 else 1.0
    np.random.seed(real.seed)
    ideal_sensors = real.noise[0] == 0.0 and real.noise[1] == 0.0 and real.quantum == 0.0 and \
        real.delay == 0 and real.velocity == 0
    for i in range(met.shape[0]):
        met[i] = 0.0
    n_late = 0
    k_bad = -1
    for k in range(nsteps):
        t = k * dt
        if k == k_fail and k > 0 and fail.brake:
            for i in range(m):
                if not is_active[i]:
                    qd[i] = 0.0  # the brake locks the failed joint: its velocity stops
        if sampled:
            cursor = sampled_at(samples, cursor, t, qr, qdr, qddr)
        else:
            for i in range(nref):
                qr[i], qdr[i], qddr[i] = reference_at(ref[0, i], ref[1, i], ref[2, i], ref[3, i],
                                                      t)
        if ideal_sensors:
            for i in range(m):
                yq[i] = q[i]
                yqd[i] = qd[i]
        else:
            r_y = sense(real, k, q, qd, dt, ybuf)
            for i in range(m):
                yq[i] = ybuf[r_y, i]
                yqd[i] = ybuf[r_y, m + i]
        if k < k_switch:
            reference(t, ref_f, qr_f, qdr_f, qddr_f)
            if k == 0:
                for i in range(nfull):
                    e0_f[i] = yq[ref_idx_f[i]] - qr_f[i]
            ctrl_full(t, yq, yqd, c_full, qr_f, qdr_f, qddr_f, e0_f, gains_f, lumped_f, dt,
                      u_full, c_full_next, diag_full, fault)
            for i in range(c_full.shape[0]):
                c_full[i] = c_full_next[i]
            for i in range(m):
                cmd[i] = u_full[i]
        else:
            if k == k_switch:
                # e(0) = y_q − q_d at the controller's first sample (eqs. 29, 54), and after a
                # failure z(0) = q̇_a + δ(0) measured then (braked laws: state [z, δ_prev])
                for i in range(nref):
                    e0[i] = yq[ref_idx[i]] - qr[i]
                if k > 0 and c.shape[0] == 2 * n:
                    for a in range(n):
                        c[a] = state0[a] + yqd[active[a]]
            ctrl(t - k_switch * dt, yq, yqd, c, qr, qdr, qddr, e0, gains, lumped_c, dt, u_ctrl,
                 c_next, diag, fault)
            for i in range(m):
                cmd[i] = 0.0
            for a in range(n):
                cmd[active[a]] = u_ctrl[a]
        for i in range(m):
            lim = u_limit[i]
            target = min(max(cmd[i], -lim), lim)
            # without lag the torque is the saturated command itself (bit for bit)
            u_joint[i] = target if lag_gain == 1.0 else \
                u_joint[i] + lag_gain * (target - u_joint[i])
        for a in range(n):
            u[a] = u_joint[active[a]]
        met[MET_SAMPLES] = k + 1
        met[MET_FAULT] = fault[0]
        e_max = 0.0
        for i in range(nref):
            e = q[ref_idx[i]] - qr[i]
            e_max = max(e_max, abs(e))
            if 2 * k >= nsteps - 1:  # the second half: t_k >= t_end / 2
                met[MET_FIXED + i] += e * e
        if 2 * k >= nsteps - 1:
            n_late += 1
        if not e_max < settle_tol:
            k_bad = k
        for a in range(n):
            met[MET_FIXED + nref + a] = max(met[MET_FIXED + nref + a], abs(u[a]))
            if k > 0:
                met[MET_FIXED + nref + n + a] += abs(u[a] - u_prev[a])
            u_prev[a] = u[a]
        if k % every == 0 or fault[0] != 0:
            r = k // every
            rec_t[r] = t
            for i in range(m):
                rec_q[r, i] = q[i]
                rec_qd[r, i] = qd[i]
                rec_y[r, i] = yq[i]
                rec_y[r, m + i] = yqd[i]
            for i in range(nref):
                rec_q_ref[r, i] = qr[i]
            for a in range(n):
                rec_u_cmd[r, a] = cmd[active[a]]
                rec_u[r, a] = u[a]
            for i in range(diag.shape[0]):
                rec_diag[r, i] = diag[i]
            for i in range(c.shape[0]):
                rec_state[r, i] = c[i]
            rec_fault[r] = fault[0]
        if fault[0] != 0:
            _finish(met, n_late, nref, CONTROLLER_FAULT, k_bad, nsteps, dt)
            return k, CONTROLLER_FAULT
        if k >= k_switch:
            for i in range(c.shape[0]):
                c[i] = c_next[i]
        # RK4 over the sample; before the failure the fully actuated arm, every joint driven
        before = k < k_fail
        kind_s = FREE if before else kind
        lumped_s = lumped_b if before else lumped
        fs_s, fdc_s = (fs_b, fdc_b) if before else (fs, fdc)
        jf_s = jf_b if before else jf
        per_joint = jf_s.shape[0] == m
        amp_s, w_s, off_s = (tau_amp_b, tau_w_b, tau_off_b) if before else \
            (tau_amp, tau_w, tau_off)
        tau1 = 0.0
        for j in range(substeps):
            ts = t + j * h
            for s in range(4):
                # stage s at (q, q̇) + step · (derivatives of stage s − 1), time ts + offset
                if s == 0:
                    for i in range(m):
                        qs[i] = q[i]
                        qds[i] = qd[i]
                    tau1 = load_at(amp_s, w_s, off_s, ts)
                else:
                    step_s = h if s == 3 else 0.5 * h
                    for i in range(m):
                        qs[i] = q[i] + step_s * kq[s - 1, i]
                        qds[i] = qd[i] + step_s * ka[s - 1, i]
                    if s != 2:
                        tau1 = load_at(amp_s, w_s, off_s, ts + step_s)
                for i in range(m):
                    kq[s, i] = qds[i]
                    qd_used[i] = qds[i] if (kind_s == FREE or is_active[i]) else 0.0
                    # friction and the load moved to the right-hand side, then the torques
                    torque[i] = -(fdc_s * qd_used[i] + fs_s * np.sign(qd_used[i]) + tau1)
                    if per_joint:
                        torque[i] -= jf_s[i, 0] * qd_used[i] + \
                            jf_s[i, 1] * math.atan(100.0 * qd_used[i])
                if before:
                    for i in range(m):
                        torque[i] += u_joint[i]
                else:
                    for a in range(n):
                        torque[active[a]] += u[a]
                if kind_s == LOCKED:
                    mass_matrix(qs, lumped_s, bflat)
                    bias(qs, qd_used, lumped_s, nb)
                    for a in range(n):
                        rhs[a] = torque[active[a]] - nb[active[a]]
                        for b in range(n):
                            baa[a, b] = bflat[active[a] * m + active[b]]
                    solve_spd_inplace(baa, rhs, n)
                    for i in range(m):
                        ka[s, i] = 0.0
                    for a in range(n):
                        ka[s, active[a]] = rhs[a]
                else:
                    forward_dynamics(qs, qd_used, torque, lumped_s, acc)
                    for i in range(m):
                        ka[s, i] = 0.0 if (kind_s == PAPER and not is_active[i]) else acc[i]
            for i in range(m):
                q[i] += h / 6.0 * (kq[0, i] + 2.0 * kq[1, i] + 2.0 * kq[2, i] + kq[3, i])
                qd[i] += h / 6.0 * (ka[0, i] + 2.0 * ka[1, i] + 2.0 * ka[2, i] + ka[3, i])
        for i in range(m):
            x_end[i] = q[i]
            x_end[m + i] = qd[i]
        for i in range(2 * m):
            if not (abs(x_end[i]) < DIVERGENCE_LIMIT):  # also catches NaN
                _finish(met, n_late, nref, DIVERGED, nsteps - 1, nsteps, dt)
                return k + 1, DIVERGED
    _finish(met, n_late, nref, DONE, k_bad, nsteps, dt)
    return nsteps, DONE


@njit(cache=True)
def _finish(met, n_late, nref, reason, k_bad, nsteps, dt):
    """Mean squares → RMS (NaN when the run stopped before its second half), stop reason, the
    settling time from the last sample k_bad whose error was not below the tolerance (NaN when
    that is the run's last sample or the run stopped early)."""
    met[MET_REASON] = reason
    met[MET_T_SETTLE] = (k_bad + 1) * dt if reason == DONE and k_bad < nsteps - 1 else np.nan
    for i in range(nref):
        met[MET_FIXED + i] = np.sqrt(met[MET_FIXED + i] / n_late) if n_late else np.nan


@njit(cache=True, nogil=True)
def run_many(step, dyn, plant, control, real, fail, x0s, plant_params, seeds, dt, substeps,
             nsteps, n_diag, mets, settle_tol, start, stop):
    """Runs r = start…stop−1 of :func:`run`, run r from state ``x0s[r]`` with the plant's
    parameters ``plant_params[r]`` (before and after a failure) and the noise seed
    ``seeds[r]``; nothing is recorded but each run's metrics ``mets[r]``. Without the GIL, so
    threads run chunks of a batch on all cores (Numba's prange cannot take the kernels,
    first-class functions, into its parallel region); Numba's generator is per thread, and
    every run seeds it, so a run's noise does not depend on the thread or the chunk."""
    m = x0s.shape[1] // 2
    n = plant.active.shape[0]
    nref = control.ref.shape[1]
    rec = Recording(np.zeros(1), np.zeros((1, m)), np.zeros((1, m)), np.zeros((1, 2 * m)),
                    np.zeros((1, nref)), np.zeros((1, n)), np.zeros((1, n)),
                    np.zeros((1, n_diag)), np.zeros((1, control.state0.shape[0])),
                    np.zeros(1, dtype=np.int64), np.zeros(2 * m), nsteps)
    for r in range(start, stop):
        mine = Plant(plant.kind, plant.active, plant_params[r], plant.tau, plant.i_fs,
                     plant.i_fd, plant.joint_friction)
        before = Plant(fail.plant.kind, fail.plant.active, plant_params[r], fail.plant.tau,
                       fail.plant.i_fs, fail.plant.i_fd, fail.plant.joint_friction)
        noise = Realism(real.u_limit, real.lag, real.noise, real.quantum, real.delay,
                        real.velocity, seeds[r])
        run(step, dyn, mine, control, noise,
            Failure(fail.k_fail, fail.k_switch, fail.brake, before, fail.control, fail.n_diag),
            x0s[r], dt,
            substeps, rec, nsteps, mets[r], settle_tol)


def plant_code(kind: str) -> int:
    """Integer code of a plant name."""
    if kind not in PLANTS:
        raise ValueError(f"unknown plant {kind!r} (known: {', '.join(PLANTS)})")
    return PLANTS.index(kind)


@njit("void(float64[::1], float64[::1], float64[::1])", cache=True)
def _unused_mass_matrix(q, lumped, out):
    """Stands in for a plant kernel the run never calls (NaN if it ever were)."""
    out[:] = np.nan


@njit("void(float64[::1], float64[::1], float64[::1], float64[::1])", cache=True)
def _unused_bias(q, qd, lumped, out):
    """Stands in for a plant kernel the run never calls (NaN if it ever were)."""
    out[:] = np.nan


@njit("void(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])", cache=True)
def _unused_forward_dynamics(q, qd, u, lumped, out):
    """Stands in for a plant kernel the run never calls (NaN if it ever were)."""
    out[:] = np.nan


def kernels_for(model, controller: str, before: str | None = None,
                kind: int = FREE):
    """(step, dyn): the kernels :func:`run` calls, as Numba first-class functions (the lumped
    twins); ``before`` is the fully actuated law of a failure run (default: ``controller``
    again, never called) and ``kind`` the plant's code (:data:`PLANTS`).

    Only the plant kernels the run calls are the model's: a locked plant needs B and n, the
    others (and the free arm before a failure) the forward dynamics. The rest are stand-ins of
    the same signature, so a model's first run compiles no kernel it does not use (each took
    2–4 s of Numba compilation for a 7-joint arm)."""
    k = model.kernels
    twin = model.lumped_twin
    locked = kind == LOCKED
    forward = kind != LOCKED or before is not None
    return ((getattr(k, twin(controller)), getattr(k, twin(before or controller))),
            ((getattr(k, twin("mass_matrix")) if locked else _unused_mass_matrix,),
             (getattr(k, twin("bias")) if locked else _unused_bias,),
             (getattr(k, twin("forward_dynamics")) if forward else _unused_forward_dynamics,),
             (k.lumped,), model.manifest["lumped"]["size"]))


def no_failure(plant: Plant, control: Control) -> Failure:
    """The :class:`Failure` of a run without one (its law is never called)."""
    return Failure(0, 0, False, plant, control, 1)


def run_loop(model, controller: str, plant: Plant, control: Control, real: Realism,
             fail: Failure, x0: np.ndarray, dt: float, substeps: int, rec: Recording,
             nsteps: int, met: np.ndarray, settle_tol: float,
             before: str | None = None) -> tuple[int, int]:
    """:func:`run` with the kernels of ``model`` (first-class functions are experimental in
    Numba, stable in the version range we pin; the warning is silenced here only)."""
    step, dyn = kernels_for(model, controller, before, plant.kind)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return run(step, dyn, plant, control, real, fail, x0, dt, substeps, rec, nsteps, met,
                   settle_tol)


def run_batch_loop(model, controller: str, plant: Plant, control: Control, real: Realism,
                   fail: Failure, x0s: np.ndarray, plant_params: np.ndarray, seeds: np.ndarray,
                   dt: float, substeps: int, nsteps: int, mets: np.ndarray, settle_tol: float,
                   threads: int, before: str | None = None) -> None:
    """:func:`run_many` with the kernels of ``model``, the runs split into ``threads``
    contiguous chunks run by as many threads (each chunk one compiled call)."""
    from concurrent.futures import ThreadPoolExecutor

    step, dyn = kernels_for(model, controller, before, plant.kind)
    n_diag = model.controllers[controller].diag_size
    runs = x0s.shape[0]
    bounds = np.linspace(0, runs, min(threads, runs) + 1).astype(int)

    def chunk(start: int, stop: int) -> None:
        run_many(step, dyn, plant, control, real, fail, x0s, plant_params, seeds, dt,
                 substeps, nsteps, n_diag, mets, settle_tol, start, stop)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        with announced(f"the batch loop of {model.name}.{controller}"):
            chunk(0, 0)  # compile (or load from cache) once, before threads race for it
        if len(bounds) == 2:
            chunk(0, runs)
            return
        with ThreadPoolExecutor(len(bounds) - 1) as pool:
            list(pool.map(chunk, bounds[:-1], bounds[1:]))
