"""``deploy franka``: the generated controller in a Franka robot's 1 kHz torque loop (pylibfranka).

One cycle: ``readOnce`` (blocks until the robot's next state, 1 ms of robot time) → the command
(our generated step through :class:`ftsm_fast.core.controller.Controller`: the py_call C step,
nothing
converted or allocated inside it) → :class:`Guard` → ``writeOnce``. The robot's conventions (the
FCI documentation, "Robot and interface specifications"), each handled here:

* the robot adds gravity compensation itself: the torque sent is u − g(q), with our g;
* joint torques within the URDF's ``<limit effort>`` (the command, and the command plus our g:
  the joint's total) and their rate within :data:`RATE_MARGIN` of the FCI's 1000 N m/s:
  :class:`Guard` clips both before sending and counts every clipped entry (a saturation is
  recorded, never a reflex of the robot);
* joint position and velocity limits (URDF ``<limit lower upper velocity>``): a trajectory that
  leaves them is refused before the motion (:meth:`Trajectory.check`); a measured state within
  half :data:`POSITION_MARGIN` of a position limit, above :data:`VELOCITY_FRACTION` of a velocity
  limit, or not finite is a fault;
* a fault (the step's own code, a non-finite command, a state past the limits) switches the
  command to a rate-limited damping −D q̇ (libfranka's impedance: the reference slowed to rest)
  for :data:`STOP_CYCLES` cycles, then the motion ends;
* the last command carries ``motion_finished`` (libfranka's end of a motion); the robot's errors
  (``ControlException``: a reflex, a communication-constraint violation; a refused command, a
  lost connection) end the run with the error in the report; ``Robot.stop()`` runs whatever else
  ends the loop, so the arm is never left in torque mode.

A passive joint (``--passive J``, a model built with that joint passive) gets zero net actuator
torque: the robot adds its gravity compensation to every joint, so the command there is −g_J(q).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ftsm_fast.core.building import ensure_built
from ftsm_fast.core.loader import Model, load_model
from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.core.scenarios import TRACK
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.toml_writer import robot_toml

ensure_cache_for(__file__)  # before the @njit(cache=True) functions below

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
#: Seconds of the reference's ramp-in from rest (and ramp-out to rest): a quintic, so q_d, q̇_d and
#: q̈_d start and end continuous (never a jump).
RAMP = 1.0
#: Cycles of damping after a fault before the motion ends.
STOP_CYCLES = 300
#: The PD baseline's gains and the stop's damping: the joint impedance of libfranka's example
#: ``joint_impedance_control`` (N m/rad, N m s/rad), for the 7 joints of a Franka arm.
PD_STIFFNESS = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
PD_DAMPING = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
#: Every this many cycles a robot state is kept for the model check (after the run).
CHECK_EVERY = 20
#: The comparison modes beside a step kernel: a PD with our Coriolis compensation in our loop,
#: and libfranka's joint impedance (``start_joint_position_control``) on the same reference.
BASELINES = ("pd", "impedance")


class DeployError(RuntimeError):
    """The run cannot start (no robot, a bad option, a trajectory past the limits)."""


@njit(cache=True)
def _smoothstep(tau: float) -> tuple[float, float, float]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives, τ clipped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return (tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau),
            30.0 * tau * tau * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


@njit(cache=True)
def _reference(t, home, moving, amp, omega, ramp, duration, q, qd, qdd):
    """q_d, q̇_d, q̈_d of :class:`Trajectory` at ``t`` into ``q``, ``qd``, ``qdd``."""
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


@dataclass
class Trajectory:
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


class LawCommand:
    """A step kernel of the model: τ = S u − g(q), S placing the driven joints' u (n,) into the
    m joints (a passive joint's command is −g there: zero net actuator torque)."""

    def __init__(self, model: Model, kernel: str, gains: dict | None) -> None:
        self.name = kernel
        # δ(0) = 0: the observer starts from rest with no disturbance assumed (Section IV's
        # δ(0) = 1 would command a torque step the rate limit clips)
        self.controller = model.controller(kernel, gains=gains, dt=1.0 / RATE, delta0=0.0)
        self.tracked = list(self.controller.tracked)
        m, driven = model.m, list(model.active)
        self.S = np.zeros((m, len(driven)))
        self.S[driven, range(len(driven))] = 1.0
        self._gravity = model.kernel("gravity")
        self.params = model.params
        self.g = np.zeros(m)
        R = len(self.tracked)
        self._ref = (np.empty(R), np.empty(R), np.empty(R))
        self.all_tracked = R == m

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.controller.reset(q, qd, 0.0, q[self.tracked])  # e(0) = 0: the run starts on q_d

    def __call__(self, t: float, q, qd, ref, tau: np.ndarray) -> int:
        """Write the command into ``tau`` (m,); return the step's fault code (0: ok)."""
        if self.all_tracked:
            u = self.controller(q, qd, t, *ref)
        else:
            for buffer, full in zip(self._ref, ref, strict=True):
                np.take(full, self.tracked, out=buffer)
            u = self.controller(q, qd, t, *self._ref)
        self._gravity(q, self.params, self.g)
        np.dot(self.S, u, out=tau)
        tau -= self.g
        return self.controller.fault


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


@dataclass
class Log:
    """What a run recorded, cycle by cycle (rows 0..cycles−1 are filled)."""

    t: np.ndarray            # (N,) robot time since the first state, s
    q: np.ndarray            # (N, m) measured
    qd: np.ndarray           # (N, m)
    q_ref: np.ndarray        # (N, m)
    tau: np.ndarray          # (N, m) the torque sent (the guard's output; q_d for impedance)
    compute_ns: np.ndarray   # (N,) from readOnce's return to writeOnce's return
    ours_ns: np.ndarray      # (N,) from readOnce's return to the call of writeOnce
    success: np.ndarray      # (N,) the state's control_command_success_rate
    cycles: int = 0
    wall_s: float = 0.0
    faults: list | None = None
    checked: list | None = None   # robot states kept for the model check
    robot_error: bool = False     # the run ended on the robot's error (a reflex)
    interrupted: bool = False     # ended by Ctrl+C

    @classmethod
    def sized(cls, cycles: int, m: int) -> Log:
        return cls(np.zeros(cycles), *(np.zeros((cycles, m)) for _ in range(4)),
                   np.zeros(cycles, dtype=np.int64), np.zeros(cycles, dtype=np.int64),
                   np.zeros(cycles), faults=[], checked=[])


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


def run(robot, command, trajectory: Trajectory, guard: Guard, duration: float) -> Log:
    """Drive ``robot`` for ``duration`` s of robot time with ``command`` (a :class:`LawCommand`,
    a :class:`PDCommand`, or ``"impedance"``: libfranka's joint impedance on q_d) along
    ``trajectory`` (its ``home`` is overwritten with the posture the robot is in)."""
    import pylibfranka as pf

    m = len(trajectory.home)
    sizes = {"trajectory": m, "guard": len(guard.effort), "robot": len(robot.read_once().q)}
    if command != "impedance":
        sizes["command"] = len(getattr(command, "g", np.zeros(m)))
    if len(set(sizes.values())) > 1:  # the guard's compiled kernels index every array by m
        raise DeployError(f"joint counts disagree: {sizes}; the model must be the robot's")
    log = Log.sized(int(duration * RATE * 1.5) + STOP_CYCLES + 10, m)
    impedance = command == "impedance"
    q, qd = np.empty(m), np.empty(m)
    ref = (np.empty(m), np.empty(m), np.empty(m))
    tau = np.zeros(m)
    damping = np.array(PD_DAMPING[:m] if m <= len(PD_DAMPING) else [10.0] * m)
    g = getattr(command, "g", np.zeros(m))  # the command's g(q) of its last call, for the guard
    zero = np.zeros(m)
    state = robot.read_once()
    trajectory.home[:] = state.q
    q[:], qd[:] = state.q, state.dq
    trajectory.at(0.0, *ref)
    # one call of each first: a first call's compilation or cache loading is not in the loop
    guard.state_fault(q, qd)
    guard.command(tau, zero)
    guard.saturated[:], guard.last[:] = 0, 0.0  # the warm-up sent nothing
    if not impedance:
        command(0.0, q, qd, ref, tau)
        command.reset(q, qd)
        tau[:] = 0.0
    stopping, stop_left, finished, k, t_first = False, STOP_CYCLES, False, 0, None
    t_ref = 0.0  # the reference's clock: the robot's, slowed to rest over a stop
    sent_last = False
    wall = time.perf_counter()
    try:
        active = robot.start_joint_position_control(pf.ControllerMode.JointImpedance) \
            if impedance else robot.start_torque_control()
        while not finished:
            state, _ = active.readOnce()
            start = time.perf_counter_ns()
            now = state.time.to_sec()
            if t_first is None:
                t_first = now
            t = now - t_first
            q[:] = state.q
            qd[:] = state.dq
            if stopping:  # q̇_d and q̈_d brought smoothly to 0 (libfranka's impedance follows)
                t_ref += (1.0 - _smoothstep((STOP_CYCLES - stop_left) / STOP_CYCLES)[0]) / RATE
            else:
                t_ref = t
            trajectory.at(min(t_ref, duration), *ref)
            if not stopping:
                why = guard.state_fault(q, qd)
                if why is None and not impedance:
                    code = command(t, q, qd, ref, tau)
                    if code:
                        why = f"the step's fault {code}"
                    elif not guard.command(tau, g):
                        why = "a non-finite torque command"
                if why is not None:
                    log.faults.append({"cycle": k, "t": t, "fault": why})
                    stopping = True
            if stopping:
                if not impedance:
                    np.multiply(damping, qd, out=tau)
                    np.negative(tau, out=tau)
                    if not guard.command(tau, g):  # no finite q̇: the torque ramps to zero
                        tau[:] = 0.0
                        guard.command(tau, g)
                stop_left -= 1
            # the end: the duration, the stop after a fault, or the log full (the robot's clock
            # ran slower than the cycles allow)
            finished = t >= duration or stop_left <= 0 or k == len(log.t) - 1
            if impedance:
                cmd = pf.JointPositions(ref[0].tolist())
            else:
                cmd = pf.Torques(tau.tolist())
            if finished:
                cmd.motion_finished = True
            log.ours_ns[k] = time.perf_counter_ns() - start
            active.writeOnce(cmd)
            log.compute_ns[k] = time.perf_counter_ns() - start
            sent_last = finished
            log.t[k] = t
            log.q[k], log.qd[k], log.q_ref[k] = q, qd, ref[0]
            log.tau[k] = ref[0] if impedance else tau
            log.success[k] = state.control_command_success_rate
            if k % CHECK_EVERY == 0:
                log.checked.append(state)
            k += 1
    except (pf.ControlException, pf.CommandException, pf.NetworkException,
            pf.InvalidOperationException, pf.RealtimeException, ValueError) as exc:
        # a reflex or a communication violation (ControlException), a refused motion (the user
        # stop, the FCI off), a lost connection; ValueError: libfranka refusing a command
        log.faults.append({"cycle": k, "t": float(log.t[max(k - 1, 0)]),
                           "fault": f"robot: {type(exc).__name__}: {exc}"})
        log.robot_error = True
    except KeyboardInterrupt:  # the report of what ran is still written (deploy)
        log.faults.append({"cycle": k, "t": float(log.t[max(k - 1, 0)]),
                           "fault": "interrupted (Ctrl+C)"})
        log.interrupted = True
    finally:
        log.cycles, log.wall_s = k, time.perf_counter() - wall
        if not sent_last:
            try:
                robot.stop()
            except Exception:  # the connection may be gone: nothing left to stop
                pass
    return log


def model_for(model: str | None, passive: int | None, root: Path = Path("models")) -> Model:
    """The model to deploy: ``model`` (a built-in name or a model folder), else the FR3's; with
    ``passive`` J (1-based), the FR3 with joint J passive, built into ``root`` on first use by
    ``python -m codegen build`` (about 40 s) and reused after."""
    if model is not None:
        chosen = load_model(model)
        if passive is not None and tuple(chosen.passive) != (passive - 1,):
            raise DeployError(f"--passive {passive}: model {chosen.name!r} has passive joints"
                              f" {[j + 1 for j in chosen.passive]}; build it with joint"
                              f" {passive} passive, or leave --model out")
        return chosen
    if passive is None:
        return load_model("fr3")
    base = load_model("fr3")
    if not 1 <= passive <= base.m:
        raise DeployError(f"--passive {passive}: the FR3 has joints 1..{base.m}")
    name = f"fr3_passive{passive}"
    robots = Path(__file__).resolve().parents[1] / "robots"
    doc = tomllib.loads((robots / "fr3.toml").read_text())
    doc.update(name=name, passive=[base.manifest["joints"][passive - 1]["name"]],
               urdf=str(robots / doc["urdf"]))
    toml = root / f"{name}.toml"
    text = robot_toml(doc, [f"written by deploy franka --passive {passive}: robots/fr3.toml,"
                            f" joint {passive} passive"])
    root.mkdir(parents=True, exist_ok=True)
    if not toml.is_file() or toml.read_text() != text:
        toml.write_text(text)
    try:
        return ensure_built(toml, root, replace=True)
    except SpecError as exc:
        raise DeployError(f"building {name}: {exc}") from None


def _command(model: Model, mode: str, gains: dict | None):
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


def deploy(*, host: str = "127.0.0.1", sim: bool = False, lockstep: bool = False,
           duration: float = 10.0,
           controller: str = "step", amp: float | None = None, omega: float | None = None,
           passive: int | None = None, gains: dict | None = None, baselines: bool = False,
           model: str | None = None, out: Path = Path("out/deploy"),
           connect_timeout: float = 60.0) -> dict:
    """Run ``controller`` (and, with ``baselines``, the PD and libfranka's impedance after it)
    on the Franka robot at ``host`` (or, with ``sim``, on a franka-sim server started here;
    with ``lockstep``, on :class:`ftsm_fast.deploy.lockstep.LockstepRobot`) for ``duration`` s
    each along the ramped ``track`` reference around the robot's posture; write
    the report into ``out`` and return it (:mod:`ftsm_fast.deploy.report`)."""
    from contextlib import nullcontext

    from ftsm_fast.deploy import franka_sim
    from ftsm_fast.deploy import report as franka_report

    chosen = model_for(model, passive)
    joints = chosen.manifest["joints"]
    modes = [controller] + [b for b in BASELINES if baselines and b != controller
                            and not (b == "impedance" and (chosen.passive or lockstep))]
    if gains and controller in BASELINES:
        raise DeployError(f"--gain/--gains: the baseline {controller!r} has fixed gains (its"
                          " table in docs/deploy.md); gains apply to a step kernel")
    if lockstep and "impedance" in modes:
        raise DeployError("--lockstep has the torque interface only: libfranka's joint"
                          " impedance runs on franka-sim (--sim) or the robot")
    commands = {mode: _command(chosen, mode, gains) for mode in modes}  # compiled before
    moving = np.ones(chosen.m)
    moving[list(chosen.passive)] = 0.0
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log_file = out / "server.log"
    server = franka_sim.simulator(log_file, lifetime=120.0 + 3.0 * duration * len(modes)) \
        if sim else nullcontext(("lockstep" if lockstep else host, None))
    logs, runs, kept = {}, {}, []
    amp = TRACK["amp"] if amp is None else amp
    omega = TRACK["omega"] if omega is None else omega
    settings = {"host": host, "sim": sim, "lockstep": lockstep, "model": chosen.name,
                "controller": controller,
                "modes": modes, "gains": gains or {}, "passive": [j + 1 for j in chosen.passive],
                "amp": amp, "omega": omega, "duration": duration,
                "ramp": Trajectory(np.zeros(1), np.zeros(1), duration=duration).ramp,
                "rate_hz": RATE, "torque_rate_limit": TORQUE_RATE}
    check = franka_report.model_check(chosen, None, [])
    try:
        with server as (address, proc):
            settings["host"] = address
            alive = (lambda: franka_sim.wait_alive(proc, log_file)) if proc is not None else None
            if lockstep:
                from ftsm_fast.deploy.lockstep import LockstepRobot

                robot = LockstepRobot()
            else:
                robot = connect(address, connect_timeout, alive)
            check_robot(chosen, robot.read_once())
            robot_model = robot.load_model()
            try:
                for mode in modes:
                    trajectory = Trajectory(np.array(robot.read_once().q), moving.copy(), amp,
                                            omega, duration)
                    trajectory.check(joints)
                    guard = Guard(joints)
                    print(f"deploy: {mode} for {duration:g} s on {address}", file=sys.stderr,
                          flush=True)
                    log = run(robot, commands[mode], trajectory, guard, duration)
                    recovered = True
                    if log.robot_error:  # out of the robot's reflex state, for the next mode
                        try:
                            robot.automatic_error_recovery()
                        except RuntimeError as exc:  # libfranka's: the robot is gone
                            log.faults.append({"cycle": log.cycles, "t": None, "fault":
                                               f"robot: the error recovery failed"
                                               f" ({type(exc).__name__}: {exc}); no further"
                                               " mode ran"})
                            recovered = False
                    logs[mode] = log
                    runs[mode] = franka_report.run_summary(log, guard, trajectory,
                                                           tuple(chosen.passive))
                    kept += log.checked
                    if log.interrupted or not recovered:
                        break
            finally:
                check = franka_report.model_check(chosen, robot_model, kept)
    finally:  # what ran is reported, whatever ended it
        if runs:
            summary = franka_report.report(runs, check, settings)
            franka_report.write(out, summary, logs)
    if any(log.interrupted for log in logs.values()):
        raise KeyboardInterrupt
    return summary
