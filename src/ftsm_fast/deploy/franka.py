"""``deploy franka``: the generated controller in a Franka robot's 1 kHz torque loop (pylibfranka).

One cycle: ``readOnce`` (blocks until the robot's next state, 1 ms of robot time) → the command
(:mod:`ftsm_fast.deploy.torque`: our generated step through
:class:`ftsm_fast.core.controller.Controller`, the py_call C step, nothing converted or
allocated inside it) → :class:`~ftsm_fast.deploy.guard.Guard` → ``writeOnce``. The robot's
conventions (the FCI documentation, "Robot and interface specifications"), each handled here:

* the robot adds gravity compensation itself: the torque sent is u − g(q), with our g;
* joint torques within the URDF's ``<limit effort>`` (the command, and the command plus our g:
  the joint's total) and their rate within ``RATE_MARGIN`` of the FCI's 1000 N m/s
  (:mod:`ftsm_fast.deploy.limits`): the guard clips both before sending and counts every
  clipped entry (a saturation is recorded, never a reflex of the robot);
* joint position and velocity limits (URDF ``<limit lower upper velocity>``): a reference that
  leaves them is refused before the motion
  (:meth:`~ftsm_fast.deploy.reference.Reference.check`); a measured state within half
  ``POSITION_MARGIN`` of a position limit, above ``VELOCITY_FRACTION`` of a velocity limit, or
  not finite is a fault;
* a fault (the step's own code, a non-finite command, a state past the limits) switches the
  command to a rate-limited damping −D q̇ (libfranka's impedance: the reference slowed to rest)
  for :data:`STOP_CYCLES` cycles, then the motion ends;
* the last command carries ``motion_finished`` (libfranka's end of a motion); the robot's errors
  (``ControlException``: a reflex, a communication-constraint violation; a refused command, a
  lost connection) end the run with the error in the report; ``Robot.stop()`` runs whatever else
  ends the loop, so the arm is never left in torque mode.

A passive joint (``--passive J``, a model built with that joint passive) gets zero net actuator
torque: the robot adds its gravity compensation to every joint, so the command there is −g_J(q).
The connection (bounded in time) and the robot check are :mod:`ftsm_fast.deploy.connection`.
"""

from __future__ import annotations

import gc
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftsm_fast.core.building import ensure_built
from ftsm_fast.core.loader import Model, load_model
from ftsm_fast.core.scenarios import TRACK
from ftsm_fast.core.validation import SpecError
from ftsm_fast.deploy.connection import check_robot, connect
from ftsm_fast.deploy.cycle import OK, STATE_FAULT, STEP_FAULT
from ftsm_fast.deploy.guard import Guard
from ftsm_fast.deploy.limits import RATE, TORQUE_RATE, DeployError
from ftsm_fast.deploy.reference import Reference, _smoothstep
from ftsm_fast.deploy.torque import BASELINES, PD_DAMPING, LawCommand, command_for
from ftsm_fast.describe.toml_writer import robot_toml

#: Cycles of damping after a fault before the motion ends.
STOP_CYCLES = 300
#: Every this many cycles a robot state is kept for the model check (after the run).
CHECK_EVERY = 20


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
    state_ns: np.ndarray     # (N,) of it: the robot's state into arrays
    control_ns: np.ndarray   # (N,) of it: then up to the command object (the control itself)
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
                   *(np.zeros(cycles, dtype=np.int64) for _ in range(4)),
                   np.zeros(cycles), faults=[], checked=[])


def run(robot, command, trajectory: Reference, guard: Guard, duration: float) -> Log:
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
    fused = isinstance(command, LawCommand)  # reference, guards and step in one call
    q, qd = np.empty(m), np.empty(m)
    ref = command.ref if fused else (np.empty(m), np.empty(m), np.empty(m))
    tau = command.tau if fused else np.zeros(m)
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
    if fused:
        command.bind(trajectory, guard)
        command.reset(q, qd)
    elif not impedance:
        command(0.0, q, qd, ref, tau)
        command.reset(q, qd)
        tau[:] = 0.0
    stopping, stop_left, finished, k, t_first = False, STOP_CYCLES, False, 0, None
    t_ref = 0.0  # the reference's clock: the robot's, slowed to rest over a stop
    sent_last = False
    wall = time.perf_counter()
    # no collection inside the loop: a cycle allocates a few objects (the robot's state, the
    # command), and a collection is tens of µs at some cycle's expense; collected after
    collecting = gc.isenabled()
    gc.disable()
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
            got = time.perf_counter_ns()
            if stopping:  # q̇_d and q̈_d brought smoothly to 0 (libfranka's impedance follows)
                t_ref += (1.0 - _smoothstep((STOP_CYCLES - stop_left) / STOP_CYCLES)[0]) / RATE
            else:
                t_ref = t
            if fused and not stopping:
                code = command.cycle(t, min(t_ref, duration), q, qd)
                why = None if code == OK else _why(code, guard, q, qd, command)
            else:
                trajectory.at(min(t_ref, duration), *ref)
                why = None
            if not stopping and not fused:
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
            controlled = time.perf_counter_ns()
            if impedance:
                cmd = pf.JointPositions(ref[0].tolist())
            else:
                cmd = pf.Torques(tau.tolist())
            if finished:
                cmd.motion_finished = True
            log.ours_ns[k] = time.perf_counter_ns() - start
            active.writeOnce(cmd)
            log.compute_ns[k] = time.perf_counter_ns() - start
            log.state_ns[k], log.control_ns[k] = got - start, controlled - got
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
        if collecting:
            gc.enable()
        if not sent_last:
            try:
                robot.stop()
            except Exception:  # the connection may be gone: nothing left to stop
                pass
    return log


def _why(code: int, guard: Guard, q: np.ndarray, qd: np.ndarray, command) -> str:
    """The fault of a fused cycle's ``code`` (:mod:`ftsm_fast.deploy.cycle`), in words."""
    if code == STATE_FAULT:
        return guard.state_fault(q, qd)
    if code == STEP_FAULT:
        return f"the step's fault {int(command.cycle.fault[0])}"
    return "a non-finite torque command"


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
    commands = {mode: command_for(chosen, mode, gains) for mode in modes}  # compiled before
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
                "ramp": Reference(np.zeros(1), np.zeros(1), duration=duration).ramp,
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
                    trajectory = Reference(np.array(robot.read_once().q), moving.copy(), amp,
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
