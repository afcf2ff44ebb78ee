"""The leaderboard's sampled-data loop on our generated double pendulum, compiled.

A second loop beside :mod:`ftsm_fast.sim.closed_loop`, because the protocol fixes an order of
operations that loop does not have: per step k (DFKI's ``Simulator.controller_step``)

1. measure: the state ``delay`` steps back (x_0 before the start), plus σ_meas ν (ν standard
   normal draws, 4 per step; :data:`~ftsm_fast.realaigym.protocol.DRAWS_PER_STEP`);
2. the controller's torque u for that measurement at t_k;
3. the motor: τ = τ_prev + k (u − τ_prev) (τ_prev the torque applied at the last step, 0 at
   the first), plus σ_u ν, clipped to ±tl per joint, plus the perturbation of the step;
4. RK4 over dt with τ held, the actuation matrix zeroing the torque of a joint whose limit is
   0, and per-joint friction b q̇ + cf atan(100 q̇).

The plant is the generated model's forward dynamics (its lumped kernel), in DFKI's angles
(:data:`~ftsm_fast.describe.double_pendulum.Q1_OFFSET`). Steps 1 and 3–4 are :func:`measure`
and :func:`advance`, shared by the compiled loop (:func:`run_compiled`, our generated laws) and
the Python loop (:func:`run_python`, any object with DFKI's ``get_control_output(x, t)``).
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.describe.double_pendulum import Q1_OFFSET
from ftsm_fast.sim.closed_loop import sampled_at

ensure_cache_for(__file__)

#: |x| beyond this ends a run (DFKI's loop goes on with inf/NaN; the check fails either way).
DIVERGENCE_LIMIT = 1e6


class PlantSetup(NamedTuple):
    """The protocol plant of one case (contiguous float64 arrays)."""

    lumped: np.ndarray   # the generated model's lumped vector of the case's parameters
    b: np.ndarray        # (2,) viscous friction
    cf: np.ndarray       # (2,) Coulomb friction (cf atan(100 q̇))
    select: np.ndarray   # (2,) the actuation matrix's diagonal (DFKI: from the torque limits)
    tl: np.ndarray       # (2,) torque limits (the motor's clip)


class Perturbations(NamedTuple):
    """What a case does to the loop (every field at its "off" value: the nominal case)."""

    delay: int               # measurement lag in steps (DFKI: int(delay / dt))
    meas_sigma: np.ndarray   # (4,) σ of the measurement noise per state
    u_sigma: np.ndarray      # (2,) σ of the torque noise per joint
    response: float          # k of τ = τ_prev + k (u − τ_prev)
    draws: np.ndarray        # (N, 10) standard normals (zeros if the case draws none)
    disturbance: np.ndarray  # (N, 2) the perturbation torque added at each step


@njit(cache=True)
def _rhs(x, tau, plant, forward_dynamics, q, qd, u, acc, out):
    """ẋ of DFKI's state x = (q1, q2, q̇1, q̇2) under torque ``tau``: B(q) q̈ = S τ − F − n
    (the generated forward dynamics of the joint torques S τ − F)."""
    q[0] = x[0] + Q1_OFFSET
    q[1] = x[1]
    qd[0] = x[2]
    qd[1] = x[3]
    for i in range(2):
        u[i] = plant.select[i] * tau[i] - (plant.b[i] * x[2 + i]
                                           + plant.cf[i] * math.atan(100.0 * x[2 + i]))
    forward_dynamics(q, qd, u, plant.lumped, acc)
    out[0] = x[2]
    out[1] = x[3]
    out[2] = acc[0]
    out[3] = acc[1]


@njit(cache=True)
def measure(k, states, pert, out):
    """Step 1 of the module docstring: what the controller sees at step k (``states`` row j
    the state after j steps)."""
    j = max(k - pert.delay, 0)
    for i in range(4):
        out[i] = states[j, i] + pert.meas_sigma[i] * pert.draws[k, i]


@njit(cache=True)
def advance(k, u, dyn, plant, pert, dt, states, torques, scratch):
    """Steps 3–4: the motor's torque for command ``u`` (2,), recorded in ``torques[k]``, and
    the RK4 step from ``states[k]`` into ``states[k + 1]``. Returns False if the state left
    :data:`DIVERGENCE_LIMIT` or is not finite."""
    forward_dynamics = dyn[0][0]
    tau = scratch[0, :2]
    for i in range(2):
        last = torques[k - 1, i] if k > 0 else 0.0
        v = last + pert.response * (u[i] - last)
        v = v + pert.u_sigma[i] * pert.draws[k, 4 + i]
        v = min(max(v, -plant.tl[i]), plant.tl[i])
        tau[i] = v + pert.disturbance[k, i]
        torques[k, i] = tau[i]
    x = states[k]
    q, qd, u, acc = scratch[1, :2], scratch[1, 2:4], scratch[2, :2], scratch[2, 2:4]
    k1, k2, k3, k4, y = scratch[4], scratch[5], scratch[6], scratch[7], scratch[8]
    _rhs(x, tau, plant, forward_dynamics, q, qd, u, acc, k1)
    for i in range(4):
        y[i] = x[i] + 0.5 * dt * k1[i]
    _rhs(y, tau, plant, forward_dynamics, q, qd, u, acc, k2)
    for i in range(4):
        y[i] = x[i] + 0.5 * dt * k2[i]
    _rhs(y, tau, plant, forward_dynamics, q, qd, u, acc, k3)
    for i in range(4):
        y[i] = x[i] + dt * k3[i]
    _rhs(y, tau, plant, forward_dynamics, q, qd, u, acc, k4)
    ok = True
    for i in range(4):
        v = x[i] + dt * ((k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0)
        states[k + 1, i] = v
        if not abs(v) < DIVERGENCE_LIMIT:
            ok = False
    return ok


class Law(NamedTuple):
    """One of our generated laws as the compiled loop runs it (all in our angles)."""

    gains: np.ndarray     # (G,)
    lumped: np.ndarray    # the controller's (nominal) lumped vector
    state0: np.ndarray    # (S,) initial controller state
    tracked: np.ndarray   # int64 (R,) tracked joints
    active: np.ndarray    # int64 (n,) actuated joints
    samples: np.ndarray   # (K, 1 + 3R) the sampled reference (t, q_d, q̇_d, q̈_d)
    n_diag: int


@njit(cache=True)
def _run_compiled(step, dyn, plant, pert, law, times, dt, states, torques):
    ctrl = step[0]
    steps = times.shape[0] - 1
    nref, n = law.tracked.shape[0], law.active.shape[0]
    yq, yqd, xm = np.zeros(2), np.zeros(2), np.zeros(4)
    qr, qdr, qddr, e0 = np.zeros(nref), np.zeros(nref), np.zeros(nref), np.zeros(nref)
    c, c_next = law.state0.copy(), law.state0.copy()
    u_ctrl, u = np.zeros(n), np.zeros(2)
    diag = np.zeros(law.n_diag)
    fault = np.zeros(1, dtype=np.int64)
    scratch = np.zeros((9, 4))
    first_fault = 0
    cursor = 0
    for k in range(steps):
        t = times[k]
        measure(k, states, pert, xm)
        yq[0] = xm[0] + Q1_OFFSET
        yq[1] = xm[1]
        yqd[0] = xm[2]
        yqd[1] = xm[3]
        cursor = sampled_at(law.samples, cursor, t, qr, qdr, qddr)
        if k == 0:
            for i in range(nref):
                e0[i] = yq[law.tracked[i]] - qr[i]
        ctrl(t, yq, yqd, c, qr, qdr, qddr, e0, law.gains, law.lumped, dt, u_ctrl, c_next, diag,
             fault)
        if fault[0] != 0 and first_fault == 0:
            first_fault = fault[0]
        for i in range(c.shape[0]):
            c[i] = c_next[i]
        u[0] = 0.0
        u[1] = 0.0
        for a in range(n):
            u[law.active[a]] = u_ctrl[a]
        if not advance(k, u, dyn, plant, pert, dt, states, torques, scratch):
            return k + 1, first_fault
    return steps, first_fault


def run_compiled(kernels, plant: PlantSetup, pert: Perturbations, law: Law, times: np.ndarray,
                 dt: float, states: np.ndarray, torques: np.ndarray) -> tuple[int, int]:
    """Run one case with a generated law; ``kernels`` = ((law,), ((forward_dynamics,),)),
    the lumped twins. ``states`` (N + 1, 4) holds x_0 in row 0 and receives the rest,
    ``torques`` (N, 2) the applied torques. Returns (steps done, the law's first fault)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return _run_compiled(kernels[0], kernels[1], plant, pert, law, times, dt, states,
                             torques)


def python_stepper(dyn):
    """``advance`` with the plant kernel of ``dyn`` frozen in (compiled once per process):
    called from Python each step, a tuple of first-class functions costs ~100 µs to type per
    call."""
    forward_dynamics = dyn[0][0]

    @njit
    def step(k, u, plant, pert, dt, states, torques, scratch):
        return advance(k, u, ((forward_dynamics,),), plant, pert, dt, states, torques,
                       scratch)
    return step


def run_python(controller, stepper, plant: PlantSetup, pert: Perturbations, times: np.ndarray,
               dt: float, states: np.ndarray, torques: np.ndarray) -> int:
    """Run one case with ``controller.get_control_output(x=…, t=…)`` (DFKI's controller API,
    in DFKI's angles) called from Python each step; ``stepper`` is :func:`python_stepper`'s.
    Returns the steps done."""
    steps = times.size - 1
    xm = np.zeros(4)
    scratch = np.zeros((9, 4))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        for k in range(steps):
            measure(k, states, pert, xm)
            u = np.asarray(controller.get_control_output(x=xm.copy(), t=float(times[k])),
                           dtype=float).reshape(2)
            if not stepper(k, np.ascontiguousarray(u), plant, pert, dt, states, torques,
                           scratch):
                return k + 1
    return steps


class Tracked(NamedTuple):
    """A trajectory tracker as the compiled loop runs it (our angles)."""

    gains: np.ndarray     # (G,)
    lumped: np.ndarray    # the controller's (nominal) lumped vector
    state0: np.ndarray    # (2,) initial observer state z
    active: int           # the actuated joint
    friction: np.ndarray  # (4,) the nominal b1, b2, cf1, cf2 the law's drift holds
    schedule: np.ndarray  # (K, 13): t, q_d (2), q̇_d (2), q̈_d (2), the surface row K (4),
    #                       u_d (1), phase (1: 0 along the trajectory, 1 in its held last row)
    n_diag: int


@njit(cache=True)
def schedule_at(schedule, j, t, row):
    """Row ``row`` (12,) of the schedule at t, linear between samples, the last row held after
    the end (the goal at rest, the upright LQR row); ``j`` the cursor. Returns the new j."""
    K = schedule.shape[0]
    while j < K - 2 and schedule[j + 1, 0] <= t:
        j += 1
    t0, t1 = schedule[j, 0], schedule[j + 1, 0]
    w = 0.0 if t <= t0 else 1.0 if t >= t1 else (t - t0) / (t1 - t0)
    for i in range(row.shape[0]):
        a = schedule[j, 1 + i]
        row[i] = a + w * (schedule[j + 1, 1 + i] - a)
    return j


@njit(cache=True)
def _run_tracker(step, dyn, plant, pert, tr, times, dt, states, torques):
    ctrl = step[0]
    steps = times.shape[0] - 1
    yq, yqd, xm = np.zeros(2), np.zeros(2), np.zeros(4)
    row = np.zeros(12)
    c, c_next = tr.state0.copy(), tr.state0.copy()
    u_ctrl, u = np.zeros(1), np.zeros(2)
    diag = np.zeros(tr.n_diag)
    fault = np.zeros(1, dtype=np.int64)
    scratch = np.zeros((9, 4))
    first_fault = 0
    cursor = 0
    for k in range(steps):
        t = times[k]
        measure(k, states, pert, xm)
        yq[0] = xm[0] + Q1_OFFSET
        yq[1] = xm[1]
        yqd[0] = xm[2]
        yqd[1] = xm[3]
        cursor = schedule_at(tr.schedule, cursor, t, row)
        ctrl(t, yq, yqd, c, row[0:2], row[2:4], row[4:6], row[6:10], row[10:11], row[11:12],
             tr.friction, tr.gains, tr.lumped, dt, u_ctrl, c_next, diag, fault)
        if fault[0] != 0 and first_fault == 0:
            first_fault = fault[0]
        for i in range(c.shape[0]):
            c[i] = c_next[i]
        u[0] = 0.0
        u[1] = 0.0
        u[tr.active] = u_ctrl[0]
        if not advance(k, u, dyn, plant, pert, dt, states, torques, scratch):
            return k + 1, first_fault
    return steps, first_fault


def run_tracker(kernels, plant: PlantSetup, pert: Perturbations, tr: Tracked,
                times: np.ndarray, dt: float, states: np.ndarray,
                torques: np.ndarray) -> tuple[int, int]:
    """:func:`run_compiled` for a trajectory tracker (``kernels`` = ((tracker,), plant
    kernels))."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return _run_tracker(kernels[0], kernels[1], plant, pert, tr, times, dt, states,
                            torques)
