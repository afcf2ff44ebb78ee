"""``python -m ftsm_fast excite MODEL --out traj.csv``: an exciting trajectory for identification.

Each joint follows a finite Fourier series (Swevers, Ganseman, Tükel, De Schutter and Van
Brussel 1997) of base frequency ω_f = 2π / duration:

    q_i(t) = q0_i + Σ_k a_ik/(k ω_f) sin(k ω_f t) − b_ik/(k ω_f) cos(k ω_f t),  k = 1 … H

periodic over the duration, so a repeated playback starts where it ended and averaging periods
reduces noise; it starts and ends at rest at q0 (mid-range of the joint limits by default). The
coefficients minimise the condition number of the column-scaled base regressor (the model's
generated ``base_regressor``) stacked over the period, within every limit the model has: the
position (the URDF's limits, 5 % inside), velocity (the smaller of ``--limits``' and the URDF's
``velocity``), acceleration and effort (the model's inverse dynamics within the URDF's
``effort``) bounds (SciPy's SLSQP, from a few random starts). A passive joint has no actuator to
play a trajectory: it is held at q0 (its coefficients 0; lock or brake it while logging). The
number of samples (duration × rate) is bounded before any work (:data:`MAX_SAMPLES`), and the
margins to each limit are reported.
The result is written as a CSV (``time``, ``q<i>``, ``qd<i>``, ``qdd<i>``) for the robot to
play; self-collision is not checked: look at it (``python -m ftsm_fast mujoco``) before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftsm_fast.core.validation import SpecError

#: Defaults of the command line.
DURATION_S, HARMONICS, RATE_HZ = 10.0, 5, 100.0
#: Default limits where the model gives none: |q − q0| ≤ 2.0 rad, |q̇| ≤ 2.0, |q̈| ≤ 8.0.
LIMITS = (2.0, 2.0, 8.0)
#: The most samples a written trajectory may have (duration × rate): 1e7 rows of 3m + 1 values.
MAX_SAMPLES = 10_000_000
#: The limits an excitation keeps, in the order of :attr:`Excitation.margins`.
LIMIT_KINDS = ("position", "velocity", "acceleration", "effort")


@dataclass
class Excitation:
    """An optimised trajectory: time (N,), q, qd, qdd (N, m), and the condition number of the
    base regressor stacked over its points (``cond``)."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    cond: float
    coefficients: np.ndarray
    #: per limit (:data:`LIMIT_KINDS`), per joint: the largest share of the bound the written
    #: samples use (≤ 1; None where the joint has no such limit)
    margins: dict = None
    #: base parameters the trajectory does not excite (a held passive joint's: singular values
    #: below 1e-8 of the largest): the condition number is over the others
    unexcited: int = 0


def fourier(coeff: np.ndarray, q0: np.ndarray, t: np.ndarray, wf: float):
    """q, q̇, q̈ (N, m) of the series with coefficients ``coeff`` (m, 2, H): a then b."""
    H = coeff.shape[2]
    k = np.arange(1, H + 1)
    s, c = np.sin(np.outer(t, k) * wf), np.cos(np.outer(t, k) * wf)  # (N, H)
    a, b = coeff[:, 0, :], coeff[:, 1, :]  # (m, H)
    q = q0 + (s / (k * wf)) @ a.T - (c / (k * wf)) @ b.T
    qd = c @ a.T + s @ b.T
    qdd = (-s * (k * wf)) @ a.T + (c * (k * wf)) @ b.T
    return q, qd, qdd


def joint_bounds(model, q0, qmax: float) -> tuple[np.ndarray, np.ndarray]:
    """(q0, per-joint bound on |q − q0|): q0 default the middle of each joint's position limits
    (the manifest's, from the URDF; 0 where a joint has none), the bound ``qmax`` or less, so
    that q stays 5 % inside the limits."""
    joints = model.manifest["joints"]
    lower = np.array([-np.inf if j.get("lower") is None else j["lower"] for j in joints])
    upper = np.array([np.inf if j.get("upper") is None else j["upper"] for j in joints])
    finite = np.isfinite(lower) & np.isfinite(upper)
    if q0 is None:
        q0 = np.where(finite, 0.5 * (np.where(finite, lower, 0.0) + np.where(finite, upper, 0.0)),
                      0.0)
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (model.m,) or not np.all(np.isfinite(q0)):
        raise SpecError(f"excite: q0 must be {model.m} finite joint positions, got {q0!r}")
    outside = np.flatnonzero((q0 <= lower) | (q0 >= upper))
    for i in outside[:1]:
        raise SpecError(f"excite: q0 of {joints[i]['name']} = {q0[i]:g} is not inside its limits"
                        f" [{lower[i]:g}, {upper[i]:g}]")
    with np.errstate(invalid="ignore"):
        room = 0.95 * np.minimum(q0 - lower, upper - q0)
    return q0, np.minimum(qmax, np.where(np.isfinite(room), room, qmax))


def excite(model, *, duration: float = DURATION_S, harmonics: int = HARMONICS,
           limits: tuple[float, float, float] = LIMITS, rate: float = RATE_HZ,
           q0: np.ndarray | None = None, starts: int = 3, seed: int = 0,
           points: int = 60) -> Excitation:
    """The trajectory of ``model`` (a loaded :class:`~ftsm_fast.Model`) minimising the condition
    number of its column-scaled base regressor at ``points`` instants of the period, with
    ``harmonics`` per joint. It starts (and, periodic, ends) at rest at ``q0``
    (:func:`joint_bounds`: default mid-range): q(0) = q0, q̇(0) = q̈(0) = 0. ``limits`` bound
    |q − q0| (less where a joint's position limits are nearer), |q̇| and |q̈|: enforced at 8
    instants per optimised one, then checked on the written samples (the coefficients scaled
    down where a sample between them exceeds a bound)."""
    from scipy.optimize import minimize

    m = model.m
    if harmonics < 2:
        raise SpecError("excite: at rest at both ends takes at least 2 harmonics per joint")
    if duration * rate > MAX_SAMPLES:
        raise SpecError(f"excite: --duration {duration:g} s at --rate {rate:g} Hz is"
                        f" {duration * rate:.3g} samples, more than {MAX_SAMPLES:.0e}: shorten"
                        " the period (a robot repeats it) or lower the rate")
    qmax, vmax, amax = limits
    q0, qbound = joint_bounds(model, q0, qmax)
    joints = model.manifest["joints"]
    vbound = np.array([min(vmax, j["velocity"]) if j.get("velocity") else vmax
                       for j in joints])
    effort = np.array([j["effort"] if j.get("effort") else np.inf for j in joints])
    limited = np.isfinite(effort)
    passive = list(model.passive)
    wf = 2 * np.pi / duration
    t_opt = np.linspace(0.0, duration, points, endpoint=False)
    t_chk = np.linspace(0.0, duration, 8 * points, endpoint=False)
    shape = (m, 2, harmonics)
    # the unit of each coefficient is a velocity: scaled so that all start within the limits
    scale = vmax / (2 * harmonics)
    k = np.arange(1, harmonics + 1)
    # at rest at t = 0: Σ b_k/(k ω) = 0 (q = q0), Σ a_k = 0 (q̇ = 0), Σ k b_k = 0 (q̈ = 0)
    rest = np.zeros((3 * m, np.prod(shape)))
    for i in range(m):
        a, b = (np.ravel_multi_index((i, ab, 0), shape) for ab in (0, 1))
        rest[3 * i, b:b + harmonics] = 1.0 / k
        rest[3 * i + 1, a:a + harmonics] = 1.0
        rest[3 * i + 2, b:b + harmonics] = k
    held = [np.ravel_multi_index((i, ab, h), shape) for i in passive for ab in (0, 1)
            for h in range(harmonics)]
    rest = np.vstack([rest, np.eye(rest.shape[1])[held]])  # a passive joint stays at q0
    project = np.eye(rest.shape[1]) - np.linalg.pinv(rest) @ rest

    def traj(x, t):
        return fourier(x.reshape(shape) * scale, q0, t, wf)

    def singular_values(x):
        q, qd, qdd = traj(x, t_opt)
        W = model.regressor(q, qd, qdd, base=True).reshape(points * m, -1)
        return np.linalg.svd(W / np.maximum(np.linalg.norm(W, axis=0), 1e-12),
                             compute_uv=False)

    # the rank a trajectory of this kind can reach (a held passive joint leaves some base
    # parameters unexcited whatever the coefficients): from a random series, structurally
    s_any = singular_values(project @ np.random.default_rng(seed + 1).uniform(-1, 1,
                                                                              np.prod(shape)))
    rank = max(1, int(np.sum(s_any > 1e-8 * s_any[0])))

    def cost(x):
        s = singular_values(x)
        return float(np.log(s[0] / max(s[rank - 1], 1e-300)))

    def shares(x, t, torque=True):
        """Per limit kind, (N, m): |value| / bound (the effort's where the joint has one)."""
        q, qd, qdd = traj(x, t)
        out = [np.abs(q - q0) / qbound, np.abs(qd) / vbound, np.abs(qdd) / amax]
        if not torque:
            return out
        tau = model.inverse_dynamics(q, qd, qdd) if limited.any() else np.zeros_like(q)
        return out + [np.where(limited, np.abs(tau) / np.where(limited, effort, 1.0), 0.0)]

    def ratios(x, t, t_effort=None):
        """Every share of a bound: the kinematic ones at ``t``, the effort at ``t_effort``
        (default ``t``; the optimiser's instants: an inverse dynamics per sample is the cost)."""
        if t_effort is None:
            return np.concatenate([r.ravel() for r in shares(x, t)])
        return np.concatenate([r.ravel() for r in shares(x, t, torque=False)]
                              + [shares(x, t_effort)[3].ravel()])

    rng = np.random.default_rng(seed)
    best = None
    for _ in range(starts):
        x0 = project @ rng.uniform(-1, 1, np.prod(shape))
        x0 *= 0.9 / max(1e-12, ratios(x0, t_chk, t_opt).max())  # a feasible start at rest
        res = minimize(cost, x0, method="SLSQP", options={"maxiter": 60},
                       constraints=[{"type": "ineq",
                                     "fun": lambda x: 1.0 - ratios(x, t_chk, t_opt)},
                                    {"type": "eq", "fun": lambda x: rest @ x}])
        if ratios(res.x, t_chk, t_opt).max() <= 1.0 + 1e-6 and np.abs(rest @ res.x).max() < 1e-9 \
                and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise SpecError("excite: no trajectory within the limits was found; widen --limits")
    t = np.arange(0.0, duration, 1.0 / rate)
    x = best.x.copy()
    x[held] = 0.0  # exactly (the projection leaves rounding)
    for _ in range(20):  # the written samples within bounds (τ is not linear in the scale)
        worst = ratios(x, t).max()
        if worst <= 1.0:
            break
        x = x / worst
    q, qd, qdd = traj(x, t)
    used = shares(x, t)
    has = [np.isfinite(qbound) & (qbound > 0), np.ones(m, bool), np.ones(m, bool), limited]
    margins = {kind: [float(u[:, j].max()) if h[j] else None for j in range(m)]
               for kind, u, h in zip(LIMIT_KINDS, used, has, strict=True)}
    s_end = singular_values(x)  # what the trajectory written excites
    excited = max(1, int(np.sum(s_end > 1e-8 * s_end[0])))
    return Excitation(t, q, qd, qdd, float(s_end[0] / s_end[excited - 1]),
                      x.reshape(shape) * scale, margins, len(s_end) - excited)


def write_csv(exc: Excitation, path) -> None:
    """``time, q1…qm, qd1…qdm, qdd1…qddm`` with a header, one row per sample."""
    m = exc.q.shape[1]
    header = ["time"] + [f"{p}{i}" for p in ("q", "qd", "qdd") for i in range(1, m + 1)]
    table = np.column_stack([exc.time, exc.q, exc.qd, exc.qdd])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
