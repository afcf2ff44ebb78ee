"""Reaching the robot: a connection bounded in time whatever the host does, and the check that
the robot is the model's before any motion."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from ftsm_fast.core.loader import Model
from ftsm_fast.deploy.limits import DeployError

#: The connection probe: one ``pylibfranka.Robot`` in a child process, which a timeout can end.
#: (The constructor holds the GIL while libfranka waits for the robot's answer, so neither a
#: thread nor a signal could bound it in this process; a host that accepts TCP on port 1337
#: and never answers would hang the command.)
_PROBE = ("import sys, pylibfranka\n"
          "try:\n"
          "    pylibfranka.Robot(sys.argv[1], pylibfranka.RealtimeConfig.kIgnore)\n"
          "except pylibfranka.NetworkException as exc:\n"
          "    print(exc, file=sys.stderr); sys.exit(3)\n")


def _probe(host: str, timeout: float) -> str | None:
    """None when a Franka robot at ``host`` answers libfranka's handshake within ``timeout``
    s, else why not (the child process is killed at the timeout)."""
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE, host], capture_output=True,
                              text=True, timeout=max(timeout, 0.5))
    except subprocess.TimeoutExpired:
        return (f"the connection was accepted but the handshake got no answer within"
                f" {max(timeout, 0.5):g} s (is it a Franka robot?)")
    if proc.returncode:
        return (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]
    return None


def connect(host: str, timeout: float, alive=None):
    """A ``pylibfranka.Robot`` at ``host`` (real-time scheduling not enforced: a simulator or a
    machine without a real-time kernel), the connection retried for ``timeout`` s while
    ``alive()`` (the simulator still running) holds: every attempt is first a probe in a child
    process (:func:`_probe`), so the whole is bounded by ``timeout`` even against a host that
    accepts the connection and never answers; a :class:`DeployError` after it."""
    import pylibfranka

    end = time.monotonic() + timeout
    while True:
        if alive is not None:
            alive()
        why = _probe(host, end - time.monotonic())
        if why is None:
            try:
                return pylibfranka.Robot(host, pylibfranka.RealtimeConfig.kIgnore)
            except pylibfranka.NetworkException as exc:
                why = str(exc)
        if time.monotonic() > end:
            raise DeployError(f"no Franka robot answered at {host} within {timeout:g} s:"
                              f" {why}")
        time.sleep(0.25)


def check_robot(model: Model, state) -> None:
    """The model and the robot agree before any motion: the robot's joint count is the model's
    and its measured posture lies within the model's position limits (a :class:`DeployError`
    naming both). Every kernel of the loop (the guard's, the step's) is then sized by the
    model's m, which is the robot's."""
    q = np.asarray(state.q, dtype=float)
    if q.shape != (model.m,):
        raise DeployError(f"model {model.name!r} has {model.m} joints, the robot reports"
                          f" {q.size}: deploy a model of this robot (its URDF), e.g. --model fr3")
    for k, (j, x) in enumerate(zip(model.manifest["joints"], q, strict=True)):
        if (j["lower"] is not None and x < j["lower"]) or \
                (j["upper"] is not None and x > j["upper"]):
            raise DeployError(f"joint {k + 1} ({j['name']}) of model {model.name!r}: the robot"
                              f" is at q = {x:.4g} rad, outside the model's limits"
                              f" [{j['lower']:g}, {j['upper']:g}]: is it this robot's model?")
