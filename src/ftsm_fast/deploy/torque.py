"""What a deploy sends each cycle: the torque of a step kernel (:class:`LawCommand`, one fused
compiled call per cycle) or of the PD baseline (:class:`PDCommand`, called with the reference),
or libfranka's joint impedance (``"impedance"``)."""

from __future__ import annotations

import numpy as np

from ftsm_fast.core.loader import Model
from ftsm_fast.deploy.cycle import LawCycle
from ftsm_fast.deploy.limits import RATE, DeployError

#: The PD baseline's gains and the stop's damping: the joint impedance of libfranka's example
#: ``joint_impedance_control`` (N m/rad, N m s/rad), for the 7 joints of a Franka arm.
PD_STIFFNESS = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
PD_DAMPING = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
#: The comparison modes beside a step kernel: a PD with our Coriolis compensation in our loop,
#: and libfranka's joint impedance (``start_joint_position_control``) on the same reference.
BASELINES = ("pd", "impedance")


class LawCommand:
    """A step kernel of the model: τ = S u − g(q), S placing the driven joints' u (n,) into the
    m joints (a passive joint's command is −g there: zero net actuator torque), with the
    reference and both guards fused into one compiled call per cycle
    (:class:`~ftsm_fast.deploy.cycle.LawCycle`)."""

    def __init__(self, model: Model, controller: str, gains: dict | None) -> None:
        self.name = controller
        # δ(0) = 0: the observer starts from rest with no disturbance assumed (Section IV's
        # δ(0) = 1 would command a torque step the rate limit clips)
        self.cycle = LawCycle(model, controller, gains, dt=1.0 / RATE, delta0=0.0)
        self.g, self.tau, self.ref, self.u = (self.cycle.g, self.cycle.tau, self.cycle.ref,
                                              self.cycle.u)

    def bind(self, trajectory, guard) -> None:
        """The run's reference and guard (:meth:`LawCycle.bind`)."""
        self.cycle.bind(trajectory, guard)

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.cycle.reset(q, qd)


class PDCommand:
    """The PD baseline in our loop: τ = K_p (q_d − q) + K_d (q̇_d − q̇) + C(q, q̇) q̇ on the driven
    joints (our Coriolis compensation; the robot adds gravity), −g on a passive one."""

    name = "pd"

    def __init__(self, model: Model) -> None:
        m = model.m
        if m != len(PD_STIFFNESS):
            raise DeployError(f"the PD baseline has gains for {len(PD_STIFFNESS)} joints (a"
                              f" Franka arm's); model {model.name!r} has {m}")
        mask = np.zeros(m)
        mask[list(model.active)] = 1.0
        self.kp, self.kd = mask * PD_STIFFNESS, mask * PD_DAMPING
        self.mask = mask
        self._bias, self._gravity = model.kernel("bias"), model.kernel("gravity")
        self.params = model.params
        self.b, self.g, self.e = np.zeros(m), np.zeros(m), np.zeros(m)

    def reset(self, q, qd) -> None:
        pass

    def __call__(self, t: float, q, qd, ref, tau: np.ndarray) -> int:
        self._bias(q, qd, self.params, self.b)
        self._gravity(q, self.params, self.g)
        np.subtract(ref[0], q, out=self.e)
        np.multiply(self.kp, self.e, out=tau)
        np.subtract(ref[1], qd, out=self.e)
        self.e *= self.kd
        tau += self.e
        np.multiply(self.mask, self.b, out=self.e)  # C q̇ + g on a driven joint, 0 on a passive
        tau += self.e
        tau -= self.g
        return 0


def command_for(model: Model, mode: str, gains: dict | None):
    """The command of ``mode``: a step kernel of the model, or a baseline (:data:`BASELINES`)."""
    if mode == "impedance":
        if model.passive:
            raise DeployError("libfranka's joint impedance drives every joint: it has no"
                              " passive-joint mode (leave it out of the baselines)")
        return "impedance"
    if mode == "pd":
        return PDCommand(model)
    if mode not in model.controllers:
        raise DeployError(f"--controller {mode}: {model.controllers.unknown(mode)} (and the"
                          f" baselines {', '.join(BASELINES)})")
    return LawCommand(model, mode, gains)
