"""One compiled call per 1 kHz cycle: what ``deploy franka`` computes between ``readOnce`` and
``writeOnce`` for a step kernel, fused (:class:`LawCycle`).

In order, inside one Numba function: the reference at the reference's clock
(:func:`ftsm_fast.deploy.reference._reference`), the state guard
(:func:`ftsm_fast.deploy.guard._state_fault`), the generated step's lumped twin (the same
kernel :class:`ftsm_fast.core.controller.Controller` runs as C) with the controller state fed
back, our g(q), τ = S u − g, and the command guard (:func:`ftsm_fast.deploy.guard._clip_command`).
Every array it reads or writes is a view of two packed buffers, sized once: the call passes
four arrays and two numbers, converts nothing and allocates nothing. The :class:`Guard` and the
:class:`Reference` of a run are bound to it (:meth:`LawCycle.bind`): their arrays are copied in
and the guard's attributes become views of the buffers, so its clipping counts stay the ones
the report reads. Python is left with the robot's state in, the torque out.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ftsm_fast.core.gains import gain_vector
from ftsm_fast.core.loader import Model
from ftsm_fast.deploy.guard import Guard, _clip_command, _state_fault
from ftsm_fast.deploy.reference import Reference, _reference

#: :meth:`LawCycle.__call__`'s codes: the cycle's command is ready (0), or why it is not.
OK, STATE_FAULT, STEP_FAULT, NOT_FINITE = 0, 1, 2, 3


class _Layout:
    """Offsets of named blocks in one packed buffer, assigned in order."""

    def __init__(self) -> None:
        self.at: dict[str, tuple[int, int]] = {}
        self.size = 0

    def add(self, name: str, size: int) -> None:
        self.at[name] = (self.size, self.size + size)
        self.size += size


def _compile(step, gravity, f_at: dict, i_at: dict):
    """The fused cycle of ``step`` (a lumped step twin) and ``gravity`` for a layout: every
    offset is a constant of the compiled function."""
    T, Q0, QD0 = f_at["t"][0], f_at["q"][0], f_at["qd"][0]
    (S0, S1), (SN0, SN1) = f_at["state"], f_at["state_next"]
    (R0, R1), (RD0, RD1), (RDD0, RDD1) = f_at["q_ref"], f_at["qd_ref"], f_at["qdd_ref"]
    (E0, E1), (G0, G1), (L0, L1) = f_at["e0"], f_at["gains"], f_at["lumped"]
    DT, (U0, U1), (DG0, DG1) = f_at["dt"][0], f_at["u"], f_at["diag"]
    (P0, P1), (GR0, GR1), (TAU0, TAU1) = f_at["params"], f_at["g"], f_at["tau"]
    (FQ0, FQ1), (FQD0, FQD1), (FQDD0, FQDD1) = f_at["ref_q"], f_at["ref_qd"], f_at["ref_qdd"]
    (H0, H1), (MV0, MV1) = f_at["home"], f_at["moving"]
    (LO0, LO1), (UP0, UP1), (V0, V1) = f_at["lower"], f_at["upper"], f_at["velocity"]
    (EF0, EF1), (LA0, LA1) = f_at["effort"], f_at["last"]
    SHAPE, T0, STEP = f_at["shape"][0], f_at["t0"][0], f_at["rate_step"][0]
    FAULT = i_at["fault"][0]
    (SA0, SA1), (TR0, TR1), (DR0, DR1) = i_at["saturated"], i_at["tracked"], i_at["driven"]

    @njit(nogil=True)
    def cycle(t, t_ref, q, qd, f, ii) -> int:
        rq, rqd, rqdd = f[FQ0:FQ1], f[FQD0:FQD1], f[FQDD0:FQDD1]
        _reference(t_ref, f[H0:H1], f[MV0:MV1], f[SHAPE], f[SHAPE + 1], f[SHAPE + 2],
                   f[SHAPE + 3], rq, rqd, rqdd)
        if _state_fault(q, qd, f[LO0:LO1], f[UP0:UP1], f[V0:V1]) != 0:
            return STATE_FAULT
        sq, sqd = f[Q0:Q0 + len(q)], f[QD0:QD0 + len(qd)]
        for j in range(len(q)):
            sq[j] = q[j]
            sqd[j] = qd[j]
        tracked = ii[TR0:TR1]
        for k in range(len(tracked)):
            f[R0 + k], f[RD0 + k], f[RDD0 + k] = rq[tracked[k]], rqd[tracked[k]], rqdd[tracked[k]]
        f[T] = t - f[T0]
        step(f[T], sq, sqd, f[S0:S1], f[R0:R1], f[RD0:RD1], f[RDD0:RDD1], f[E0:E1], f[G0:G1],
             f[L0:L1], f[DT], f[U0:U1], f[SN0:SN1], f[DG0:DG1], ii[FAULT:FAULT + 1])
        if ii[FAULT] != 0:
            return STEP_FAULT
        for k in range(S1 - S0):
            f[S0 + k] = f[SN0 + k]
        g, tau, u, driven = f[GR0:GR1], f[TAU0:TAU1], f[U0:U1], ii[DR0:DR1]
        gravity(sq, f[P0:P1], g)
        for j in range(len(tau)):
            tau[j] = -g[j]
        for k in range(len(driven)):
            tau[driven[k]] += u[k]
        if not _clip_command(tau, f[LA0:LA1], f[STEP], f[EF0:EF1], g, ii[SA0:SA1]):
            return NOT_FINITE
        return OK

    return cycle


class LawCycle:
    """A step kernel of ``model`` fused with the deploy loop's reference, guard and gravity.

    Parameters
    ----------
    model : Model
        The deployed model (Numba backend).
    controller : str
        A controller of ``model.controllers``.
    gains : dict, optional
        Gain overrides by name (``gain_vector``).
    dt : float
        The sample period, s.
    delta0 : float
        δ(0) of z(0) = q̇(0) + δ(0) (eq. 16).

    Attributes
    ----------
    tau : ndarray, shape (m,)
        The command of the last call (a view: overwritten by the next).
    g : ndarray, shape (m,)
        Our g(q) of the last call.
    ref : tuple of ndarray, shape (m,) each
        q_d, q̇_d, q̈_d of the last call.
    u, state, diag : ndarray
        The step's u (n,), controller state (S,) and diagnostics (D,).
    """

    def __init__(self, model: Model, controller: str, gains: dict | None, *, dt: float,
                 delta0: float) -> None:
        twin = model.lumped_twin(controller)
        entry = model.controllers[controller]
        m, args = model.m, {a["name"]: a["size"] for a in model.arguments(twin)}
        self.entry, self.delta0, self.m = entry, delta0, m
        f, i = _Layout(), _Layout()
        for name in ("t", "q", "qd", "state", "q_ref", "qd_ref", "qdd_ref", "e0", "gains",
                     "lumped", "dt", "u", "state_next", "diag"):
            f.add(name, args[name])
        f.add("params", len(model.params))
        for name in ("g", "tau", "ref_q", "ref_qd", "ref_qdd", "home", "moving", "lower",
                     "upper", "velocity", "effort", "last"):
            f.add(name, m)
        for name, size in (("shape", 4), ("t0", 1), ("rate_step", 1)):
            f.add(name, size)
        for name, size in (("fault", 1), ("saturated", m), ("tracked", len(entry.tracked)),
                           ("driven", len(model.active))):
            i.add(name, size)
        self.f, self.ii = np.zeros(f.size), np.zeros(i.size, dtype=np.int64)
        self._f = {k: self.f[a:b] for k, (a, b) in f.at.items()}
        self._i = {k: self.ii[a:b] for k, (a, b) in i.at.items()}
        self._f["gains"][:] = gain_vector(model, controller, gains)
        self._f["lumped"][:] = model.lumped
        self._f["params"][:] = model.params
        self._f["dt"][0] = dt
        self._i["tracked"][:] = entry.tracked
        self._i["driven"][:] = model.active
        self.tau, self.g, self.u = self._f["tau"], self._f["g"], self._f["u"]
        self.state, self.diag = self._f["state"], self._f["diag"]
        self.ref = (self._f["ref_q"], self._f["ref_qd"], self._f["ref_qdd"])
        self.fault = self._i["fault"]
        self._cycle = _compile(getattr(model.kernels, twin), model.kernels.gravity, f.at, i.at)
        # compiled now, not in the first cycle (on a reference at rest: no division by 0)
        self._f["shape"][:] = 0.0, 0.0, 1.0, 2.0
        q, qd = np.zeros(m), np.zeros(m)
        self._cycle(0.0, 0.0, q, qd, self.f, self.ii)
        self.reset(q, qd)

    def bind(self, trajectory: Reference, guard: Guard) -> None:
        """Take ``trajectory``'s shape and ``guard``'s limits and state into the buffers; the
        guard's arrays become views of them (what the cycle clips and counts, the guard
        reports)."""
        f = self._f
        f["home"][:], f["moving"][:] = trajectory.home, trajectory.moving
        f["shape"][:] = trajectory.amp, trajectory.omega, trajectory.ramp, trajectory.duration
        f["rate_step"][0] = guard.step
        for name in ("lower", "upper", "velocity", "effort", "last"):
            f[name][:] = getattr(guard, name)
            setattr(guard, name, f[name])
        self._i["saturated"][:] = guard.saturated
        guard.saturated = self._i["saturated"]

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Start a run on the reference (e(0) = 0) from ``q``, ``qd`` (m,) at t = 0."""
        self.entry.initial_state(qd, self.delta0, 0.0, out=self.state)
        tracked = list(self.entry.tracked)
        self._f["e0"][:] = self.entry.initial_error(q, np.asarray(q)[tracked])
        self._f["t0"][0] = 0.0
        self.u[:] = 0.0
        self.fault[0] = 0

    def __call__(self, t: float, t_ref: float, q: np.ndarray, qd: np.ndarray) -> int:
        """One cycle at robot time ``t`` (s since the run's first state) and reference time
        ``t_ref`` (≤ the reference's duration) from the measured ``q``, ``qd`` (m,):
        :data:`OK` with :attr:`tau` ready to send, else :data:`STATE_FAULT`,
        :data:`STEP_FAULT` (code in :attr:`fault`) or :data:`NOT_FINITE`."""
        return self._cycle(t, t_ref, q, qd, self.f, self.ii)
