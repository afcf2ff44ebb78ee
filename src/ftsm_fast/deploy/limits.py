"""The Franka interface's limits a deploy keeps to (the FCI documentation, "Robot and interface
specifications"), and the error of a run that cannot start."""

from __future__ import annotations

#: The FCI's control rate (Hz) and its limit on the commanded torques' rate (N m/s, every joint).
RATE = 1000.0
TORQUE_RATE = 1000.0
#: The guard keeps the torque rate this fraction below the limit: the protocol carries torques as
#: float32, and a change of exactly 1 N m per cycle arrives a rounding above it.
RATE_MARGIN = 0.95
#: The reference keeps this far (rad) from a position limit; a measured q within half of it of a
#: limit is a fault.
POSITION_MARGIN = 0.1
#: A measured |q̇| above this fraction of a joint's velocity limit is a fault; the reference stays
#: below half of it.
VELOCITY_FRACTION = 0.9


class DeployError(RuntimeError):
    """The run cannot start (no robot, a bad option, a trajectory past the limits)."""
