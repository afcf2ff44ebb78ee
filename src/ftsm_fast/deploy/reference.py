"""The reference a deploy tracks: the ``track`` scenario's sine around the posture the robot is
in, ramped in from rest and out to rest (quintic: q_d, q̇_d and q̈_d never jump), checked
against the joints' limits before any motion."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.core.scenarios import TRACK
from ftsm_fast.deploy.limits import POSITION_MARGIN, DeployError

ensure_cache_for(__file__)  # before the @njit(cache=True) functions below

#: Seconds of the reference's ramp-in from rest (and ramp-out to rest): a quintic, so q_d, q̇_d and
#: q̈_d start and end continuous (never a jump).
RAMP = 1.0


@njit(cache=True)
def _smoothstep(tau: float) -> tuple[float, float, float]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives, τ clipped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return (tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau),
            30.0 * tau * tau * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


@njit(cache=True)
def _reference(t, home, moving, amp, omega, ramp, duration, q, qd, qdd):
    """q_d, q̇_d, q̈_d of :class:`Reference` at ``t`` into ``q``, ``qd``, ``qdd``."""
    if t < duration - ramp:
        r, r1, r2 = _smoothstep(t / ramp)
        r1 /= ramp
    else:
        r, r1, r2 = _smoothstep((duration - t) / ramp)
        r1 /= -ramp
    r2 /= ramp * ramp
    s, c = math.sin(omega * t), math.cos(omega * t)
    y, y1, y2 = amp * s, amp * omega * c, -amp * omega * omega * s
    for i in range(len(q)):
        q[i] = home[i] + moving[i] * r * y
        qd[i] = moving[i] * (r1 * y + r * y1)
        qdd[i] = moving[i] * (r2 * y + 2.0 * r1 * y1 + r * y2)


@dataclass
class Reference:
    """q_d(t) = home + r(t) amp sin(ω t) on the ``moving`` joints (the others hold home), r a
    quintic ramp from 0 to 1 over ``ramp`` s and back to 0 over the last ``ramp`` s of
    ``duration``: the ``track`` scenario (:func:`ftsm_fast.core.scenarios.track`) around the posture
    the robot is in, started and ended at rest."""

    home: np.ndarray          # (m,)
    moving: np.ndarray        # (m,) 1.0 on the joints that move, 0.0 elsewhere
    amp: float = TRACK["amp"]
    omega: float = TRACK["omega"]
    duration: float = 10.0
    ramp: float = RAMP

    def __post_init__(self) -> None:
        self.ramp = min(self.ramp, self.duration / 2.0)

    def at(self, t: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
        """Write q_d, q̇_d, q̈_d (m,) at time ``t`` into ``q``, ``qd``, ``qdd`` (no allocation)."""
        _reference(t, self.home, self.moving, self.amp, self.omega, self.ramp, self.duration,
                   q, qd, qdd)

    def check(self, joints: list[dict]) -> None:
        """Refuse a reference that comes closer than :data:`POSITION_MARGIN` to a position limit or
        faster than half a velocity limit (``joints``: the manifest's)."""
        speed = self.amp * (self.omega + 1.875 / self.ramp)  # max |q̇_d|: |ṙ| ≤ 15/8 / ramp
        for i, j in enumerate(joints):
            if not self.moving[i] and j["lower"] is None:
                continue
            lo, hi = self.home[i] - self.amp * self.moving[i], \
                self.home[i] + self.amp * self.moving[i]
            if j["lower"] is not None and lo < j["lower"] + POSITION_MARGIN or \
                    j["upper"] is not None and hi > j["upper"] - POSITION_MARGIN:
                raise DeployError(
                    f"--amp {self.amp:g}: joint {i + 1} ({j['name']}) would span"
                    f" [{lo:.4g}, {hi:.4g}] rad around its posture {self.home[i]:.4g}, closer than"
                    f" {POSITION_MARGIN:g} rad to its limits [{j['lower']}, {j['upper']}]:"
                    " move the robot away from the limit or lower --amp")
            if self.moving[i] and j.get("velocity") is not None and \
                    speed > 0.5 * j["velocity"]:
                raise DeployError(f"--amp {self.amp:g} --omega {self.omega:g}: joint {i + 1}"
                                  f" ({j['name']}) would reach {speed:.3g} rad/s, above half its"
                                  f" velocity limit {j['velocity']:g} rad/s")
