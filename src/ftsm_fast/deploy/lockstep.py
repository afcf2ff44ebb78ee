"""A simulated Franka FR3 in lockstep with the torque loop: ``deploy franka --lockstep``.

franka-sim (:mod:`ftsm_fast.deploy.franka_sim`) is the robot's protocol against a MuJoCo arm paced
by
the wall clock, so a loaded machine that misses cycles changes what a run measures: it is the
real-time check. This is the other half: the same loop (:func:`ftsm_fast.deploy.franka.run`, its
guard
and its commands, unchanged) against an in-process MuJoCo FR3 that advances one millisecond per
``readOnce``/``writeOnce`` pair, whatever the wall clock does — what a run tracks, faults and
commands is then a property of the controller, not of the machine (the deploy tests' tracking
bounds hold on any load).

The arm is the meshless FR3 MJCF the package ships (``robots/fr3.xml``, the one franka-sim
simulates: its joint damping, armature and friction loss as authored), driven the way the FCI
drives a robot: the torque written is the joint torque on top of the robot's own gravity
compensation (MuJoCo's per-body ``gravcomp``), the model's position actuators disabled. Only
the torque interface exists (no libfranka impedance, no libfranka ``Model``): the model check
against libfranka is franka-sim's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftsm_fast.deploy.franka_sim import FR3_MJCF

#: The FCI's cycle (s): one ``readOnce`` per cycle, the state 1 ms of robot time apart.
CYCLE = 1e-3
#: The posture the arm starts in (franka-sim's start posture, rad).
START = (0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785)


class _Time:
    def __init__(self, seconds: float) -> None:
        self._s = seconds

    def to_sec(self) -> float:
        return self._s


@dataclass
class LockstepState:
    """The fields of libfranka's ``RobotState`` the loop reads."""

    q: list
    dq: list
    time: _Time
    control_command_success_rate: float = 1.0
    O_ddP_O: list = field(default_factory=lambda: [0.0, 0.0, -9.81])


class _ActiveTorqueControl:
    def __init__(self, robot: LockstepRobot) -> None:
        self.robot = robot

    def readOnce(self):  # noqa: N802  (libfranka's name)
        return self.robot.read_once(), CYCLE

    def writeOnce(self, command) -> None:  # noqa: N802
        tau = np.asarray(command.tau_J, dtype=float)
        if tau.shape != (self.robot.m,) or not np.isfinite(tau).all():
            raise ValueError(f"lockstep FR3: a torque command of {tau.size} finite values is"
                             f" needed, got {command.tau_J!r}")
        self.robot.advance(tau)
        if command.motion_finished:
            self.robot.active = None


class LockstepRobot:
    """The FR3 in MuJoCo, one cycle per ``writeOnce`` (see the module docstring); the subset
    of ``pylibfranka.Robot`` that :func:`ftsm_fast.deploy.franka.run` uses."""

    def __init__(self, mjcf: str | Path = FR3_MJCF, q0=START) -> None:
        import mujoco

        spec = mujoco.MjSpec.from_file(str(mjcf))
        spec.option.timestep = CYCLE
        # the torque interface: no position servo; the robot compensates gravity itself
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
        for body in spec.bodies:
            body.gravcomp = 1.0
        self._mj = mujoco
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.m = self.model.nv
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)
        self.active = None

    def read_once(self) -> LockstepState:
        d = self.data
        return LockstepState(d.qpos.tolist(), d.qvel.tolist(), _Time(d.time))

    def advance(self, tau: np.ndarray) -> None:
        """One cycle under the joint torques ``tau`` (m,), held over it."""
        self.data.qfrc_applied[:] = tau
        self._mj.mj_step(self.model, self.data)

    def start_torque_control(self) -> _ActiveTorqueControl:
        self.active = _ActiveTorqueControl(self)
        return self.active

    def start_joint_position_control(self, mode):
        raise NotImplementedError("the lockstep FR3 has only the torque interface (libfranka's"
                                  " joint impedance runs on franka-sim or the robot)")

    def stop(self) -> None:
        self.active = None

    def load_model(self) -> None:
        return None  # no libfranka Model: the model check is franka-sim's

    def automatic_error_recovery(self) -> None:
        pass
