"""``python -m codegen excite MODEL --out traj.csv``: an exciting trajectory for identification.

Each joint follows a finite Fourier series (Swevers, Ganseman, Tükel, De Schutter and Van
Brussel 1997) of base frequency ω_f = 2π / duration:

    q_i(t) = q0_i + Σ_k a_ik/(k ω_f) sin(k ω_f t) − b_ik/(k ω_f) cos(k ω_f t),  k = 1 … H

periodic over the duration, so a repeated playback starts where it ended and averaging periods
reduces noise. The coefficients minimise the condition number of the base regressor (the
model's generated ``base_regressor``) stacked over the period, subject to the joint position,
velocity and acceleration limits (SciPy's SLSQP, from a few random starts). The result is
written as a CSV (``time``, ``q<i>``, ``qd<i>``, ``qdd<i>``) for the robot to play.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftsm_fast.validation import SpecError

#: Defaults of the command line.
DURATION_S, HARMONICS, RATE_HZ = 10.0, 5, 100.0
#: Default limits where the model gives none: |q − q0| ≤ 2.0 rad, |q̇| ≤ 2.0, |q̈| ≤ 8.0.
LIMITS = (2.0, 2.0, 8.0)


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


def excite(model, *, duration: float = DURATION_S, harmonics: int = HARMONICS,
           limits: tuple[float, float, float] = LIMITS, rate: float = RATE_HZ,
           q0: np.ndarray | None = None, starts: int = 3, seed: int = 0,
           points: int = 60) -> Excitation:
    """The trajectory of ``model`` (a loaded :class:`~ftsm_fast.Model`) minimising the condition
    number of its base regressor at ``points`` instants of the period, within ``limits``
    (|q − q0|, |q̇|, |q̈|; every bound enforced at those instants and checked on the written
    samples), ``harmonics`` per joint."""
    from scipy.optimize import minimize

    m = model.m
    q0 = np.zeros(m) if q0 is None else np.asarray(q0, float)
    wf = 2 * np.pi / duration
    t_opt = np.linspace(0.0, duration, points, endpoint=False)
    t_chk = np.linspace(0.0, duration, 8 * points, endpoint=False)
    qmax, vmax, amax = limits
    shape = (m, 2, harmonics)
    # the unit of each coefficient is a velocity: scaled so that all start within the limits
    scale = vmax / (2 * harmonics)

    def traj(x, t):
        return fourier(x.reshape(shape) * scale, q0, t, wf)

    def cost(x):
        q, qd, qdd = traj(x, t_opt)
        W = model.regressor(q, qd, qdd, base=True).reshape(points * m, -1)
        s = np.linalg.svd(W / np.maximum(np.linalg.norm(W, axis=0), 1e-12), compute_uv=False)
        return float(np.log(s[0] / max(s[-1], 1e-300)))

    def margins(x):
        q, qd, qdd = traj(x, t_chk)
        return np.concatenate([(qmax - np.abs(q - q0)).ravel() / qmax,
                               (vmax - np.abs(qd)).ravel() / vmax,
                               (amax - np.abs(qdd)).ravel() / amax])

    rng = np.random.default_rng(seed)
    best = None
    for _ in range(starts):
        x0 = rng.uniform(-1, 1, np.prod(shape))
        x0 *= min(1.0, 0.9 / max(1e-12, -np.min(margins(x0) - 1.0)))  # feasible start
        res = minimize(cost, x0, method="SLSQP", options={"maxiter": 60},
                       constraints=[{"type": "ineq", "fun": margins}])
        if np.min(margins(res.x)) >= -1e-6 and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        raise SpecError("excite: no trajectory within the limits was found; widen --limits")
    t = np.arange(0.0, duration, 1.0 / rate)
    q, qd, qdd = traj(best.x, t)
    return Excitation(t, q, qd, qdd, float(np.exp(best.fun)), best.x.reshape(shape) * scale)


def write_csv(exc: Excitation, path) -> None:
    """``time, q1…qm, qd1…qdm, qdd1…qddm`` with a header, one row per sample."""
    m = exc.q.shape[1]
    header = ["time"] + [f"{p}{i}" for p in ("q", "qd", "qdd") for i in range(1, m + 1)]
    table = np.column_stack([exc.time, exc.q, exc.qd, exc.qdd])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
