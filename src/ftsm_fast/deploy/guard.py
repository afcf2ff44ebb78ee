"""The command's last line before the robot: :class:`Guard` (limits of the state, the torque and
its rate; compiled, allocation-free)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.deploy.limits import (
    POSITION_MARGIN,
    RATE,
    RATE_MARGIN,
    TORQUE_RATE,
    VELOCITY_FRACTION,
)

ensure_cache_for(__file__)  # before the @njit(cache=True) functions below


@njit(cache=True)
def _state_fault(q, qd, lower, upper, velocity) -> int:
    """0, or i + 1 if joint i is past its (shrunk) position limits, −(i + 1) if past its speed
    (a NaN is past both: the comparisons are written so that it fails them)."""
    for i in range(len(q)):
        if not lower[i] <= q[i] <= upper[i]:
            return i + 1
        if not abs(qd[i]) <= velocity[i]:
            return -(i + 1)
    return 0


@njit(cache=True)
def _clip_command(tau, last, step, effort, g, saturated) -> bool:
    """Clip ``tau`` in place to ±effort, to ±effort − g (the joint's total, the robot adding g)
    and to last ± step, count clipped entries; False (tau untouched) if an entry is not
    finite."""
    for i in range(len(tau)):
        if not (math.isfinite(tau[i]) and math.isfinite(g[i])):
            return False
    for i in range(len(tau)):
        lo = max(last[i] - step, -effort[i], -effort[i] - g[i])
        hi = max(min(last[i] + step, effort[i], effort[i] - g[i]), lo)  # |g| > 2 effort: lo
        if tau[i] > hi:
            tau[i] = hi
            saturated[i] += 1
        elif tau[i] < lo:
            tau[i] = lo
            saturated[i] += 1
        last[i] = tau[i]
    return True


class Guard:
    """The command's last line before the robot: a state past the limits or a non-finite command
    is a fault; the torque is clipped to the effort limits, then its change per cycle to
    TORQUE_RATE / RATE; clipped entries are counted per joint. Allocates nothing per call."""

    def __init__(self, joints: list[dict], rate: float = RATE) -> None:
        inf = math.inf
        self.effort = np.array([inf if j["effort"] is None else j["effort"] for j in joints])
        self.lower = np.array([-inf if j["lower"] is None else j["lower"] + POSITION_MARGIN / 2
                               for j in joints])
        self.upper = np.array([inf if j["upper"] is None else j["upper"] - POSITION_MARGIN / 2
                               for j in joints])
        self.velocity = np.array([inf if j.get("velocity") is None
                                  else VELOCITY_FRACTION * j["velocity"] for j in joints])
        self.step = RATE_MARGIN * TORQUE_RATE / rate
        m = len(joints)
        self.last = np.zeros(m)         # the torque sent last cycle
        self.saturated = np.zeros(m, dtype=np.int64)
        self.names = [j["name"] for j in joints]

    def state_fault(self, q: np.ndarray, qd: np.ndarray) -> str | None:
        """Why the measured state is past the limits, or None."""
        code = _state_fault(q, qd, self.lower, self.upper, self.velocity)
        if code == 0:
            return None
        i = abs(code) - 1
        if code > 0:
            return (f"joint {i + 1} ({self.names[i]}) at q = {q[i]:.4g} rad, within"
                    f" {POSITION_MARGIN / 2:g} rad of its position limit")
        return (f"joint {i + 1} ({self.names[i]}) at |q̇| = {abs(qd[i]):.4g} rad/s, above"
                f" {VELOCITY_FRACTION:g} of its velocity limit")

    def command(self, tau: np.ndarray, g: np.ndarray) -> bool:
        """Clip ``tau`` (m,) in place to the effort limits (of the command and of the command
        plus ``g`` (m,), the gravity the robot adds) and to the rate limit; False if it was not
        finite (then it is left as it came: the caller replaces it)."""
        return _clip_command(tau, self.last, self.step, self.effort, g, self.saturated)
