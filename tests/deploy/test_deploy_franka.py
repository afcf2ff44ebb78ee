"""``deploy franka``: the controller in the Franka protocol's 1 kHz torque loop.

Without a robot: the ramped reference starts and ends at rest and is differentiated right (by
finite differences, an independent route), the guard clips torque and torque rate and refuses a
non-finite command, a reference past a position limit is refused before any motion, the PD's
Coriolis compensation is C(q, q̇) q̇, and the FR3 model is the served URDF (Pinocchio parses it).
Against the FR3 in lockstep (MuJoCo in this process, one cycle per command: nothing here depends
on the machine's load): tracking within a bound with zero faults, a passive joint, a NaN caught
before it is sent, the saturated share. Against a franka-sim server on loopback (slow: it starts a
MuJoCo server in its own environment, paced by the wall clock): only what timing cannot change —
the report's keys, no fault of ours, the model check against libfranka's own Model, a huge torque
clipped before the robot sees it, a reflex recovered from, a bounded connect.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import ftsm_fast
from ftsm_fast.deploy import franka
from ftsm_fast.deploy.connection import check_robot, connect
from ftsm_fast.deploy.guard import Guard
from ftsm_fast.deploy.limits import RATE, RATE_MARGIN, TORQUE_RATE, DeployError
from ftsm_fast.deploy.reference import Reference
from ftsm_fast.deploy.torque import LawCommand, PDCommand

FR3_URDF = Path(ftsm_fast.__file__).parent / "robots" / "fr3.urdf"
HOME = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])  # the server's start posture


@pytest.fixture(scope="module")
def fr3():
    return ftsm_fast.load_model("fr3")


def test_reference_starts_and_ends_at_rest_and_its_derivatives_are_right():
    traj = Reference(HOME.copy(), np.ones(7), amp=0.2, omega=1.3, duration=4.0, ramp=1.0)
    q, qd, qdd = np.empty(7), np.empty(7), np.empty(7)
    for t in (0.0, 4.0):
        traj.at(t, q, qd, qdd)
        assert np.allclose(q, HOME, atol=1e-15) and np.allclose(qd, 0.0, atol=1e-15)
        assert np.allclose(qdd, 0.0, atol=1e-12)
    h = 1e-5
    for t in np.linspace(0.05, 3.95, 40):  # across both ramps and the plateau
        traj.at(t - h, q, qd, qdd)
        q0, qd0 = q.copy(), qd.copy()
        traj.at(t + h, q, qd, qdd)
        q1, qd1 = q.copy(), qd.copy()
        traj.at(t, q, qd, qdd)
        assert np.allclose((q1 - q0) / (2 * h), qd, atol=1e-7)
        assert np.allclose((qd1 - qd0) / (2 * h), qdd, atol=1e-6)


def test_a_passive_joint_holds_its_posture_in_the_reference():
    moving = np.ones(7)
    moving[6] = 0.0
    traj = Reference(HOME.copy(), moving, duration=4.0)
    q, qd, qdd = np.empty(7), np.empty(7), np.empty(7)
    traj.at(1.5, q, qd, qdd)
    assert q[6] == HOME[6] and qd[6] == 0.0 and qdd[6] == 0.0
    assert abs(q[0] - HOME[0]) > 0.05


def test_guard_clips_the_torque_and_its_rate_and_counts_every_clipped_entry(fr3):
    guard = Guard(fr3.manifest["joints"])
    step = RATE_MARGIN * TORQUE_RATE / RATE
    tau = np.array([1e6, -1e6, 0.5, 0.0, 30.0, 0.0, 0.0])
    zero = np.zeros(7)
    assert guard.command(tau, zero)
    assert np.allclose(tau, [step, -step, 0.5, 0.0, step, 0.0, 0.0])
    assert guard.saturated.tolist() == [1, 1, 0, 0, 1, 0, 0]
    for _ in range(200):  # held for 200 cycles: the rate limit walks it up to the effort limit
        tau[:] = [1e6, -1e6, 0.5, 0.0, 30.0, 0.0, 0.0]
        guard.command(tau, zero)
    effort = [j["effort"] for j in fr3.manifest["joints"]]
    assert tau[0] == effort[0] and tau[1] == -effort[1] and tau[4] == effort[4] == 12.0
    assert tau[2] == 0.5
    g = np.array([0.0, 30.0, 0.0, -20.0, 0.0, 0.0, 0.0])  # the robot adds it: the total counts
    for _ in range(200):
        tau[:] = [0.0, 1e6, 0.0, -1e6, 0.0, 0.0, 0.0]
        guard.command(tau, g)
    assert tau[1] == effort[1] - 30.0 and tau[3] == -effort[3] + 20.0


def test_guard_refuses_a_non_finite_command_and_leaves_it_for_the_caller(fr3):
    guard = Guard(fr3.manifest["joints"])
    for bad in (math.nan, math.inf):
        tau = np.zeros(7)
        tau[3] = bad
        assert not guard.command(tau, np.zeros(7))
        assert np.all(guard.last == 0.0)
        assert not guard.command(np.zeros(7), np.full(7, bad))  # nor a non-finite g


def test_a_state_past_the_limits_is_a_fault_that_names_the_joint(fr3):
    guard = Guard(fr3.manifest["joints"])
    assert guard.state_fault(HOME, np.zeros(7)) is None
    q = HOME.copy()
    upper = -0.1458  # joint 4's upper limit (URDF); a fault within POSITION_MARGIN / 2 of it
    q[3] = upper - 0.04
    assert "joint 4 (joint4)" in guard.state_fault(q, np.zeros(7))
    q[3] = upper - 0.06
    assert guard.state_fault(q, np.zeros(7)) is None
    q[3] = math.nan  # a sensor that fails is a fault, not a comparison that passes
    assert "joint 4 (joint4)" in guard.state_fault(q, np.zeros(7))
    qd = np.zeros(7)
    qd[4] = 5.0  # joint 5: limit 5.26 rad/s
    assert "joint 5 (joint5)" in guard.state_fault(HOME, qd)


def test_a_reference_past_a_position_limit_is_refused_before_any_motion(fr3):
    home = HOME.copy()
    home[3] = -0.2  # joint 4 sits 0.054 rad below its upper limit
    with pytest.raises(DeployError, match=r"joint 4 \(joint4\).*--amp"):
        Reference(home, np.ones(7), amp=0.2).check(fr3.manifest["joints"])
    with pytest.raises(DeployError, match="velocity limit"):
        Reference(HOME.copy(), np.ones(7), amp=0.5, omega=10.0).check(
            fr3.manifest["joints"])


def test_pd_baseline_compensates_coriolis_and_leaves_gravity_to_the_robot(fr3, rng):
    pd = PDCommand(fr3)
    q, qd = HOME + 0.2 * rng.standard_normal(7), rng.standard_normal(7)
    ref = (q.copy(), qd.copy(), np.zeros(7))  # on the reference: no PD term
    tau = np.empty(7)
    pd(0.0, q, qd, ref, tau)
    assert np.allclose(tau, fr3.coriolis(q, qd) @ qd, rtol=1e-12, atol=1e-12)


def test_law_command_sends_law_44_of_the_models_dynamics_minus_gravity(fr3):
    """The torque the loop sends, against observer + law 44 written in NumPy from the model's
    own B(q), n(q, q̇) = C q̇ + g and g(q) (dense inverse, no generated step): τ = u − g off
    the reference, after a reset that starts the run on it (e(0) = 0, δ(0) = 0)."""
    from ftsm_fast.core.gains import named_gains
    from ftsm_fast.testing.numpy_reference import law44_step

    law = LawCommand(fr3, "step", None)
    traj = Reference(HOME.copy(), np.ones(7), amp=0.2, omega=1.3, duration=4.0, ramp=1.0)
    guard = Guard(fr3.manifest["joints"])
    guard.effort[:] = np.inf  # the guard's clipping is tested on its own
    guard.step = np.inf
    law.bind(traj, guard)
    law.reset(HOME.copy(), np.zeros(7))
    q, qd = HOME + 0.01 * np.arange(1, 8), np.full(7, 0.1)
    t = 1.5
    assert law.cycle(t, t, q, qd) == 0
    ref = (np.empty(7), np.empty(7), np.empty(7))
    traj.at(t, *ref)
    for mine, want in zip(law.ref, ref, strict=True):  # the reference the law tracked
        assert np.array_equal(mine, want)
    x = dict(t=t, q=q, qd=qd, state=np.zeros(14), q_ref=ref[0], qd_ref=ref[1],
             qdd_ref=ref[2], e0=np.zeros(7), dt=1e-3)
    want = law44_step(np.linalg.inv(fr3.mass_matrix(q)), fr3.bias(q, qd), fr3.active, x,
                      named_gains(fr3, "step"))
    expected = want["u"] - fr3.gravity(q)
    assert np.max(np.abs(want["u"])) > 1.0  # off the reference: a command, not 0
    assert np.allclose(law.tau, expected, rtol=1e-8, atol=1e-8 * np.max(np.abs(expected)))
    # the state of the sample fed back: the next cycle starts from state_next
    assert np.allclose(law.cycle.state, want["state_next"], rtol=1e-9, atol=1e-12)


def test_the_fused_cycle_reports_each_fault_before_anything_is_sent(fr3):
    from ftsm_fast.deploy.cycle import NOT_FINITE, STATE_FAULT, STEP_FAULT

    law = LawCommand(fr3, "step", None)
    guard = Guard(fr3.manifest["joints"])
    law.bind(Reference(HOME.copy(), np.ones(7), duration=4.0), guard)
    law.reset(HOME.copy(), np.zeros(7))
    far = HOME.copy()
    far[3] = 10.0
    assert law.cycle(0.1, 0.1, far, np.zeros(7)) == STATE_FAULT
    assert law.cycle(-1.0, 0.0, HOME.copy(), np.zeros(7)) == STEP_FAULT  # t before the start
    assert int(law.cycle.fault[0]) == 5
    law.reset(HOME.copy(), np.zeros(7))
    law.cycle._f["lumped"][0] = np.inf  # a model that yields no finite command
    assert law.cycle(0.1, 0.1, HOME.copy(), np.zeros(7)) in (STEP_FAULT, NOT_FINITE)
    assert guard.saturated.sum() == 0 and np.all(guard.last == 0.0)  # nothing was sent


def test_manifest_joints_carry_the_urdf_limits(fr3):
    root = ET.parse(FR3_URDF).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    for joint in fr3.manifest["joints"]:
        limit = limits[joint["name"]]
        for key in ("effort", "velocity", "lower", "upper"):
            assert joint[key] == float(limit.get(key))


def test_fr3_model_at_armature_zero_is_the_served_urdf_for_pinocchio(fr3, rng):
    pin = pytest.importorskip("pinocchio")
    robot = pin.buildModelFromUrdf(str(FR3_URDF))
    data = robot.createData()
    rigid = ftsm_fast.load_model("fr3", params={f"ia{i + 1}": 0.0 for i in range(7)})
    for _ in range(5):
        q, qd = HOME + 0.3 * rng.standard_normal(7), rng.standard_normal(7)
        M = pin.crba(robot, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(rigid.mass_matrix(q), M, rtol=0, atol=1e-12 * np.abs(M).max())
        tau0 = pin.rnea(robot, data, q, qd, np.zeros(7))
        assert np.allclose(rigid.bias(q, qd), tau0, rtol=0, atol=1e-11 * np.abs(tau0).max())
    arm = [fr3.params[fr3.param_names.index(f"ia{i + 1}")] for i in range(7)]
    assert arm == [0.195] * 4 + [0.074] * 3  # robots/fr3.toml: the menagerie's rotor inertia


def test_unknown_controller_is_refused_before_connecting(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftsm_fast", "deploy", "franka", "--controller",
                           "nope", "--out", str(tmp_path / "d"), "--connect-timeout", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--controller nope" in proc.stderr and "step_implicit" in proc.stderr


def test_no_robot_at_the_host_is_a_clear_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftsm_fast", "deploy", "franka", "--host",
                           "127.0.0.253", "--connect-timeout", "0.5", "--out",
                           str(tmp_path / "d")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "no Franka robot answered at 127.0.0.253" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_host_that_accepts_and_never_answers_is_refused_within_the_timeout(tmp_path):
    """A TCP server on port 1337 that accepts and says nothing: libfranka's handshake would wait
    as long as it likes (its constructor holds the GIL); the command ends within
    --connect-timeout with one line."""
    import socket
    import threading
    import time

    from ftsm_fast.deploy import franka_sim

    address = franka_sim.free_address()
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((address, franka_sim.COMMAND_PORT))
    server.listen(8)
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                pass
    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        start = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "ftsm_fast", "deploy", "franka", "--host",
                               address, "--connect-timeout", "3", "--out", str(tmp_path / "d")],
                              capture_output=True, text=True, timeout=120)
        elapsed = time.monotonic() - start
    finally:
        stop.set()
        thread.join()
        for conn in accepted:
            conn.close()
        server.close()
    assert proc.returncode == 2 and accepted, proc.stderr
    assert f"no Franka robot answered at {address} within 3 s" in proc.stderr
    assert "got no answer" in proc.stderr and "Traceback" not in proc.stderr
    assert elapsed < 30  # (the interpreter's start and imports, then at most the timeout)


class _State:
    def __init__(self, q):
        self.q = q


def test_a_model_of_another_robot_is_refused_before_any_motion(fr3):
    """A 3-joint model on the 7-joint robot: refused naming both counts (before, it reached the
    torque loop and the guard's kernels indexed past its 3-entry limit arrays)."""
    arm3 = ftsm_fast.load_model("arm3")
    with pytest.raises(DeployError, match="model 'arm3' has 3 joints, the robot reports"
                                                 " 7"):
        check_robot(arm3, _State(list(HOME)))
    far = HOME.copy()
    far[0] = 4.0
    with pytest.raises(DeployError, match=r"joint 1 \(joint1\) of model 'fr3': the"
                                                 r" robot is at q = 4 rad, outside"):
        check_robot(fr3, _State(list(far)))
    check_robot(fr3, _State(list(HOME)))

    class _Robot:
        def read_once(self):
            return _State(list(HOME))
    traj = Reference(HOME[:3].copy(), np.ones(3), duration=1.0)
    with pytest.raises(DeployError, match="joint counts disagree"):
        franka.run(_Robot(), LawCommand(arm3, "step", None), traj,
                   Guard(arm3.manifest["joints"]), 1.0)


# -- against a franka-sim server on loopback ----------------------------------------------------

@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    from ftsm_fast.deploy import franka_sim

    log = tmp_path_factory.mktemp("franka-sim") / "server.log"
    with franka_sim.simulator(log, lifetime=600.0) as (address, proc):
        yield connect(address, 120.0, lambda: franka_sim.wait_alive(proc, log))


class _Bad:
    """A command that is fine until ``cycle``, then writes ``value`` into joint 1's torque."""

    name = "bad"

    def __init__(self, cycle: int, value: float) -> None:
        self.cycle, self.value, self.k = cycle, value, 0

    def reset(self, q, qd) -> None:
        self.k = 0

    def __call__(self, t, q, qd, ref, tau) -> int:
        tau[:] = 0.0
        if self.k >= self.cycle:
            tau[0] = self.value
        self.k += 1
        return 0


def test_a_nan_command_is_caught_before_it_is_sent(fr3):
    from ftsm_fast.deploy.lockstep import LockstepRobot

    traj = Reference(HOME.copy(), np.zeros(7), duration=2.0)
    log = franka.run(LockstepRobot(), _Bad(300, math.nan), traj,
                     Guard(fr3.manifest["joints"]), 2.0)
    n = log.cycles
    assert [f["fault"] for f in log.faults] == ["a non-finite torque command"]
    assert np.all(np.isfinite(log.tau[:n]))
    assert n == 300 + franka.STOP_CYCLES  # then the damping stop, then the end of the motion


@pytest.mark.slow
def test_a_torque_far_past_the_limit_is_clipped_not_sent(robot, fr3):
    guard = Guard(fr3.manifest["joints"])
    traj = Reference(HOME.copy(), np.zeros(7), duration=2.0)
    log = franka.run(robot, _Bad(100, 1e4), traj, guard, 0.12)  # ends before it moves far
    n = log.cycles
    assert log.faults == []                    # no reflex of the robot: the guard clipped it
    step = RATE_MARGIN * TORQUE_RATE / RATE
    assert np.allclose(log.tau[100:n, 0], step * np.arange(1, n - 99))  # the rate, not 1e4
    assert np.abs(np.diff(log.tau[:n], axis=0)).max() <= TORQUE_RATE / RATE
    assert guard.saturated[0] == n - 100   # every cycle from the 100th on


@pytest.mark.slow
def test_deploy_on_franka_sim_speaks_the_protocol_and_reports(tmp_path):
    """Against franka-sim, paced by the wall clock: what the machine's load cannot change — every
    mode runs and reports, nothing of ours faults (a late cycle may make the robot reflex: its
    fault starts with "robot:"), and our model is libfranka's. How well it tracks is the
    lockstep tests' (below); the real-time figures are python -m benchmarks.deploy's."""
    out = tmp_path / "deploy"
    summary = franka.deploy(sim=True, duration=3.0, baselines=True, out=out)
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    for key in ("cycles", "command_success_rate", "rms_rad", "compute_ns", "faults",
                "model_check_rel"):
        assert key in summary
    assert set(summary["compute_ns"]) >= {"median", "p99_9", "max"}
    assert list(summary["runs"]) == ["step", "pd", "impedance"]
    for mode, r in summary["runs"].items():
        assert all(f["fault"].startswith("robot:") for f in r["faults"]), (mode, r["faults"])
        assert r["cycles"] > 100, mode
    check = summary["model_check_rel"]
    assert check["mass"] < 1e-9 and check["coriolis"] < 1e-9 and check["states"] > 5
    assert (out / "report.md").is_file() and (out / "deploy_step.png").is_file()


def test_deploy_in_lockstep_tracks_with_zero_faults_whatever_the_load(tmp_path):
    """The same loop against the FR3 in MuJoCo advanced one cycle per command: the tracking, the
    faults and the cycle count are the controller's, not the machine's."""
    summary = franka.deploy(lockstep=True, duration=3.0, baselines=True, out=tmp_path / "d")
    assert list(summary["runs"]) == ["step", "pd"]  # no libfranka impedance in lockstep
    for mode, r in summary["runs"].items():
        assert r["faults"] == [], mode
        assert r["cycles"] == 3002 if mode == "step" else r["cycles"] >= 3001, mode
        assert r["rms_rad"]["overall"] < 1e-2, mode
        assert r["command_success_rate"]["min"] == 1.0
    shares = summary["runs"]["step"]["saturations"]["share_per_joint"]
    assert len(shares) == 7 and max(shares) > 0.05  # law 44's switching: rate-limited
    from ftsm_fast.deploy.report import saturation_warnings

    (warning,) = saturation_warnings(summary)
    assert warning.startswith("warning: step: the guard clipped") and "step_implicit" in warning


def test_gains_for_a_baseline_are_refused_not_ignored(tmp_path):
    with pytest.raises(DeployError, match="the baseline 'pd' has fixed gains"):
        franka.deploy(lockstep=True, duration=2.5, controller="pd", gains={"k1": 3.0},
                      out=tmp_path / "d")


def test_the_continuous_switching_law_is_not_shaped_by_the_rate_limit(tmp_path):
    """docs/deploy.md's advice for a real arm: step_implicit tracks at least as well as law
    44's sign switching and the guard clips it in under 5 % of the cycles on every joint."""
    implicit = franka.deploy(lockstep=True, duration=3.0, controller="step_implicit",
                             out=tmp_path / "i")
    step = franka.deploy(lockstep=True, duration=3.0, out=tmp_path / "s")
    assert implicit["faults"] == []
    assert max(implicit["saturations"]["share_per_joint"]) < 0.05
    assert implicit["rms_rad"]["overall"] <= step["rms_rad"]["overall"]


@pytest.mark.slow
def test_passive_joint_runs_to_the_end_with_zero_net_torque(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the passive model is built into ./models
    summary = franka.deploy(lockstep=True, duration=2.5, passive=7, out=tmp_path / "deploy")
    assert summary["settings"]["model"] == "fr3_passive7"
    assert summary["faults"] == [] and summary["cycles"] >= 2500
    assert summary["rms_rad"]["per_joint"][6] is None      # not tracked
    assert summary["rms_rad"]["overall"] < 1e-2
    (passive,) = summary["passive"]
    assert passive["joint"] == 7
    lo, hi = passive["excursion_rad"]
    assert lo <= 0.0 <= hi and hi - lo < 0.2    # not driven along the others' 0.2 rad sine
    model = ftsm_fast.load_model(tmp_path / "models" / "fr3_passive7")
    assert model.passive == (6,)
    law = LawCommand(model, "step", None)   # zero net torque: −g on the passive joint
    guard = Guard(model.manifest["joints"])
    guard.step = np.inf
    law.bind(Reference(HOME.copy(), np.ones(7), duration=4.0), guard)
    q, qd = HOME.copy(), np.zeros(7)
    law.reset(q, qd)
    assert law.cycle(0.5, 0.5, q, qd) == 0
    g = model.gravity(q)
    assert law.tau[6] == -g[6]
    assert np.allclose(law.tau[:6], law.u - g[:6], atol=1e-12)


def test_passive_joint_of_a_given_model_must_match():
    with pytest.raises(DeployError, match="--passive 7: model 'fr3' has passive joints"):
        franka.model_for("fr3", 7)


class _NoClip(Guard):
    """A guard that lets every finite command through: what the robot does without ours."""

    def command(self, tau, g) -> bool:
        return bool(np.all(np.isfinite(tau)))


@pytest.mark.slow
def test_a_robot_reflex_ends_the_run_with_the_error_and_the_robot_recovers(robot, fr3):
    traj = Reference(HOME.copy(), np.zeros(7), duration=1.0)
    log = franka.run(robot, _Bad(50, 20.0), traj, _NoClip(fr3.manifest["joints"]), 1.0)
    assert log.robot_error and log.cycles == 51       # the step of 20 N m reached the robot
    (fault,) = log.faults
    assert fault["fault"].startswith("robot: ") and "controller_torque_discontinuity" in \
        fault["fault"]
    robot.automatic_error_recovery()                  # out of the reflex: a new motion runs
    log = franka.run(robot, _Bad(10**9, 0.0), traj, Guard(fr3.manifest["joints"]), 0.2)
    assert log.faults == [] and log.cycles >= 190


@pytest.mark.slow
def test_the_simulator_ends_when_the_process_that_started_it_is_killed(tmp_path):
    import os
    import signal
    import time

    log = tmp_path / "server.log"
    parent = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\nfrom pathlib import Path\nfrom ftsm_fast.deploy import franka_sim\n"
        "with franka_sim.simulator(Path(sys.argv[1]), 600.0) as (address, proc):\n"
        "    print(proc.pid, flush=True)\n    time.sleep(600)\n"), str(log)],
        stdout=subprocess.PIPE, text=True)
    server = int(parent.stdout.readline())
    os.kill(parent.pid, signal.SIGKILL)               # no finally runs: the watchdog must
    parent.wait()
    end = time.monotonic() + 30.0
    stat = Path(f"/proc/{server}/stat")
    while time.monotonic() < end:
        try:  # gone, or a zombie no one reaped yet (its state field is Z)
            if stat.read_text().rsplit(")", 1)[1].split()[0] == "Z":
                break
        except (FileNotFoundError, ProcessLookupError):
            break
        time.sleep(0.2)
    else:
        os.kill(server, signal.SIGKILL)
        pytest.fail("the franka-sim server outlived its parent by 30 s")
