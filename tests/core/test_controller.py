"""``Model.controller``: a step with its state for your own loop. Fed the samples the compiled
closed loop measured, it commands the torques that loop commanded (so its reset gives the loop's
z(0), e(0) and time origin, and it feeds its state back as the loop does); it never raises,
allocates nothing per call, and refuses a bad set-up naming the argument."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from ftsm_fast import load_model, run_scenario
from ftsm_fast.core.gains import GainError
from ftsm_fast.core.registry import UnknownController


@pytest.mark.parametrize("scenario, kernel", [("A1", "step"), ("A2", "step_locked"),
                                              ("B", "step_free")])
def test_controller_commands_what_the_compiled_loop_commanded(scenario, kernel):
    arm = load_model("arm3")
    gains = {"eps1": 7.0} if kernel != "step_free" else {"k3": 4.0}
    run = run_scenario(scenario, controller=kernel, duration=0.5, gains=gains)
    traj, sc = run.traj, run.scenario
    dt = 1.0 / run.settings["rate"]
    ctrl = arm.controller(kernel, gains=gains, dt=dt)
    q_ref0 = sc.reference(0.0)[0]
    late = arm.controller(kernel, gains=gains, dt=dt)  # the same run, its clock started at 10 s
    ctrl.reset(traj.q[0], traj.qd[0], q_ref0=q_ref0)
    late.reset(traj.q[0], traj.qd[0], t0=10.0, q_ref0=q_ref0)
    for k, t in enumerate(traj.t):
        q_ref, qd_ref, qdd_ref = sc.reference(float(t))
        u = ctrl(traj.q[k], traj.qd[k], t, q_ref, qd_ref, qdd_ref)
        assert ctrl.fault == traj.fault[k]
        # the C step (py_call) computes the Numba step's bits, which the loop ran
        np.testing.assert_array_equal(u, traj.u[k], err_msg=f"sample {k}")
        np.testing.assert_allclose(late(traj.q[k], traj.qd[k], 10.0 + t, q_ref, qd_ref, qdd_ref),
                                   u, rtol=1e-9, atol=1e-9)
    for name, _ in traj.diag_layout:
        np.testing.assert_array_equal(ctrl.diagnostics()[name], traj.block(name)[-1])


def test_controller_call_allocates_nothing_and_never_raises():
    arm = load_model("arm3")
    ctrl = arm.controller("step", dt=1e-3)
    ctrl.reset(np.array([0.5, 0.0, 0.0]), np.zeros(3))
    q, qd, r = np.array([0.5, 0.0, 0.0]), np.zeros(3), np.zeros(2)
    for _ in range(100):
        ctrl(q, qd, 0.0, r, r, r)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(10_000):
        ctrl(q, qd, k * 1e-3, r, r, r)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename")
                if s.size_diff > 0 and "tracemalloc" not in str(s.traceback))
    assert grown < 1024, grown
    assert ctrl.fault == 0
    # a wrong length (NumPy would broadcast a scalar, [x] or a (1, m) row), a value that is no
    # number or one float64 cannot hold: fault 4, u = 0, never an exception
    for bad in (np.zeros(2), 0.5, [0.5], np.zeros((1, 3)), "q", None, [object()] * 3,
                [10**400, 0, 0]):
        u = ctrl(bad, qd, 0.0)
        assert ctrl.fault == 4 and not u.any(), bad
    for t in (10**400, "t", None):
        ctrl(q, qd, t)
        assert ctrl.fault == 4
    # every argument is checked before any is written: a bad qd_ref keeps the last good q_ref
    ctrl(q, qd, 0.0, np.full(2, 0.1))
    ctrl(q, qd, 0.0, np.full(2, 0.7), np.zeros(3))
    assert ctrl.fault == 4 and np.array_equal(ctrl._step.q_ref, np.full(2, 0.1))
    ctrl(list(q), list(qd), 0.0, [0.1, 0.1])  # sequences of the right length are read too
    assert ctrl.fault == 0
    # a non-finite measurement is the kernel's fault 1, the state held
    for bad in (np.array([np.nan, 0.0, 0.0]), [0.0, np.inf, 0.0]):
        state = ctrl.state.copy()
        u = ctrl(bad, qd, 0.0)
        assert ctrl.fault == 1 and not u.any() and np.array_equal(ctrl.state, state)


def test_controller_refuses_a_bad_set_up_naming_the_argument():
    arm = load_model("arm3")
    with pytest.raises(ValueError, match="controller: dt must be > 0"):
        arm.controller("step", dt=0.0)
    with pytest.raises(GainError, match="alpha1"):
        arm.controller("step", dt=1e-3, gains={"alpha1": 9.0})
    with pytest.raises(UnknownController, match="has no controller 'stepp'"):
        arm.controller("stepp", dt=1e-3)
    ctrl = arm.controller("step", dt=1e-3)
    with pytest.raises(ValueError, match=r"q0 must have shape \(3,\)"):
        ctrl.reset(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match=r"q_ref0 must have shape \(2,\)"):
        ctrl.reset(np.zeros(3), np.zeros(3), q_ref0=np.zeros(3))


@pytest.mark.parametrize("bad", [
    np.array([0.5, 0.0, 0.0]) + 0j,  # NumPy would drop the imaginary part (and warn)
    np.ma.masked_array([1e6, 0.0, 0.0], mask=[True, False, False]),  # the mask ignored
    np.array(["0.5", "0", "0"]),  # parsed
    ["0.5", "0", "0"],
    np.array([True, False, False]),
    [0.5, 0.0, 1j],
])
def test_an_argument_numpy_would_cast_with_a_loss_is_fault_4(bad):
    import warnings

    ctrl = load_model("arm3").controller("step", dt=1e-3)
    ctrl.reset(np.array([0.5, 0.0, 0.0]), np.zeros(3))
    ref = (np.zeros(2), np.full(2, 2 * np.pi), np.zeros(2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a call that promises never to raise, warnings as errors
        u = ctrl(bad, np.zeros(3), 0.0, *ref)
        assert ctrl.fault == 4 and not u.any()
        u = ctrl(np.zeros(3), bad, 0.0, *ref)
        assert ctrl.fault == 4 and not u.any()
        ctrl(np.array([0.5, 0.0, 0.0]), np.zeros(3), 0.0, *ref)
        assert ctrl.fault == 0


def test_a_time_before_the_runs_start_is_fault_5_not_a_huge_torque():
    """t < t0 (3 s early): the surfaces' offsets e(0) e^(−φ t) would be evaluated before the
    start (|u| ≈ 1.2e6 N m from rest); it is the kernel's fault 5 with u = 0."""
    arm = load_model("arm3")
    ctrl = arm.controller("step", dt=1e-3)
    ctrl.reset(np.array([0.5, 0.0, 0.0]), np.zeros(3), t0=10.0)
    ref = (np.zeros(2), np.full(2, 2 * np.pi), np.zeros(2))
    u = ctrl(np.array([0.5, 0.0, 0.0]), np.zeros(3), 7.0, *ref)
    assert ctrl.fault == 5 and not u.any()
    assert "t >= 0" in arm.manifest["faults"]["5"]["meaning"]
    u = ctrl(np.array([0.5, 0.0, 0.0]), np.zeros(3), 10.0, *ref)
    assert ctrl.fault == 0 and 0 < np.abs(u).max() < 1e4


def test_a_controller_is_never_copied_and_shows_what_it_is():
    import copy
    import pickle

    arm = load_model("arm3")
    ctrl = arm.controller("step_locked", dt=1e-3)
    for clone in (copy.copy, copy.deepcopy, pickle.dumps):
        with pytest.raises(TypeError, match="make another with model.controller"):
            clone(ctrl)
    assert repr(ctrl) == ("<Controller 'step_locked' (law 44) of 'arm3': joints [joint1, joint2,"
                          " joint3 (braked)], tracks [joint1, joint2], dt = 0.001 s, fault 0>")
    assert repr(arm).startswith("<Model 'arm3' (planar, numba): 3 joints [joint1, joint2, joint3"
                                " (braked)], 2 actuated;")


def test_a_faulting_call_writes_nothing_and_a_failed_reset_changes_nothing():
    ctrl = load_model("arm3").controller("step", dt=1e-3)
    q = np.array([0.5, 0.0, 0.0])
    ctrl.reset(q, np.zeros(3))
    ctrl(q, np.zeros(3), 0.0, [5.0, 5.0], np.zeros((2, 1)), np.zeros(2))  # a (2, 1) q̇_d
    assert ctrl.fault == 4
    u = ctrl(q, np.zeros(3), 0.0).copy()  # the last good reference: 0, not the 5 of above
    ctrl.reset(q, np.zeros(3))
    assert np.array_equal(u, ctrl(q, np.zeros(3), 0.0, np.zeros(2), np.zeros(2), np.zeros(2)))
    state = ctrl.state.copy()
    with pytest.raises(ValueError, match="t0"):
        ctrl.reset(np.ones(3), np.ones(3), t0=float("nan"))
    assert np.array_equal(ctrl.state, state) and ctrl.t0 == 0.0
    ctrl(q, np.zeros(3), np.bool_(True))
    assert ctrl.fault == 4
