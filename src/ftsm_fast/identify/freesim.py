"""Free simulation of an identified model: from a logged state, driven by the logged torques,
with nothing fed back — the error a control engineer sees when the model predicts the robot.

A torque model is any ``torque(q, qd, qdd) -> tau`` of (W, m) arrays, affine in q̈ (inverse
dynamics with friction). Its forward dynamics is q̈ = M⁻¹(τ − h) with h = torque(q, q̇, 0) and
M's columns torque(q, q̇, e_i) − h: any model (ours, DFKI's plant, a fold of the
cross-validation) runs the same integrator. Windows start every ``window`` seconds of each
contiguous stretch of a log (the samples kept between masked ones), each from the logged q and
the filtered q̇ at its start, integrated by RK4 at the log's rate with the logged τ held over
each step; all windows of a log run side by side (one batch)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: The free-simulation windows reported (s).
WINDOWS_S = (0.5, 2.0)

TorqueModel = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def forward(torque: TorqueModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """q̈ (W, m) of ``torque`` under τ (W, m) at q, q̇ (W, m) (module docstring): h and M's
    columns from one call of ``torque`` on the W states repeated m + 1 times."""
    W, m = q.shape
    qdd = np.zeros((m + 1, W, m))
    qdd[1:, :, :] = np.eye(m)[:, None, :]
    out = torque(np.tile(q, (m + 1, 1)), np.tile(qd, (m + 1, 1)),
                 qdd.reshape(-1, m)).reshape(m + 1, W, m)
    h = out[0]
    M = np.moveaxis(out[1:] - h, 0, 2)  # M[:, :, i] = τ(e_i) − h
    return np.linalg.solve(M, (tau - h)[:, :, None])[:, :, 0]


def windows(t: np.ndarray, length: float) -> list[np.ndarray]:
    """Index ranges (each (L,), L samples of ``length`` s) of the windows of sample times ``t``
    (N,) of one or more logs one after the other: consecutive, within stretches without a gap (a
    step above 1.5 × the median) or a new log (a step back in time)."""
    steps = np.diff(t)
    dt = float(np.median(steps[steps > 0]))
    cuts = np.flatnonzero((steps > 1.5 * dt) | (steps <= 0)) + 1
    L = int(round(length / dt)) + 1
    out = []
    for part in np.split(np.arange(len(t)), cuts):
        out += [part[k:k + L] for k in range(0, len(part) - L + 1, L - 1)]
    return out


@dataclass
class FreeRun:
    """The simulated angles ``q`` and velocities ``qd`` (W, L, m) of W windows of L samples
    (their sample indices ``index`` (W, L)), and ``diverged`` (W,): a window whose state stopped
    being finite."""

    q: np.ndarray
    qd: np.ndarray
    index: np.ndarray
    diverged: np.ndarray


def simulate(torque: TorqueModel, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
             tau: np.ndarray, length: float) -> FreeRun:
    """The free runs of ``length`` s of ``torque`` over one or more logs (one after the other):
    sample times t (N,), angles q, filtered velocities q̇ and torques τ (N, m) (module
    docstring)."""
    steps = np.diff(t)
    L = int(round(length / float(np.median(steps[steps > 0])))) + 1
    index = np.array(windows(t, length), dtype=int).reshape(-1, L)
    W, L = index.shape
    m = q.shape[1]
    out, vel = np.full((W, L, m), np.nan), np.full((W, L, m), np.nan)
    if W == 0:
        return FreeRun(out, vel, index, np.zeros(0, dtype=bool))
    x, v = q[index[:, 0]].copy(), qd[index[:, 0]].copy()
    out[:, 0], vel[:, 0] = x, v
    with np.errstate(all="ignore"):
        for k in range(L - 1):
            h = (t[index[:, k + 1]] - t[index[:, k]])[:, None]
            u = tau[index[:, k]]
            a1 = forward(torque, x, v, u)
            x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
            a2 = forward(torque, x2, v2, u)
            x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = forward(torque, x3, v3, u)
            x4, v4 = x + h * v3, v + h * a3
            a4 = forward(torque, x4, v4, u)
            x = x + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            bad = ~(np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(v), axis=1))
            x[bad], v[bad] = np.nan, np.nan  # a diverged window stays NaN (no solve of inf)
            out[:, k + 1], vel[:, k + 1] = x, v
    return FreeRun(out, vel, index, ~np.all(np.isfinite(out), axis=(1, 2)))


def angle_rmse(run: FreeRun, q: np.ndarray) -> dict:
    """Per joint: the RMSE (rad) of the simulated angles against the logged ``q`` (N, m) over
    the windows that stayed finite, and how many windows there were and diverged."""
    ok = ~run.diverged
    err = run.q[ok] - q[run.index[ok]]
    rmse = np.sqrt(np.mean(err ** 2, axis=(0, 1))) if ok.any() else np.full(q.shape[1], np.nan)
    return {"rmse": rmse.tolist(), "windows": int(len(ok)), "diverged": int((~ok).sum())}
