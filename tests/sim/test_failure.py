"""An actuator failure mid-run: the fully actuated law before it is law 44 on every joint, the
brake locks the failed joint without a jump in q, the run's own law takes over after the
detection delay, and without a brake the joint goes free."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.core.gains import gain_vector
from ftsm_fast.core.loader import load_model
from ftsm_fast.sim.experiments import run_scenario, simulate_batch
from ftsm_fast.sim.realism import RealismError
from ftsm_fast.testing.numpy_reference import law44_step
from tests.helpers.step_reference import symbolic_dynamics

RATE, T_F, DELAY = 1000.0, 2.0, 0.05
K_F, K_SW = 2000, 2050  # the samples of t_f and t_f + detection delay at 1 kHz
FAIL = dict(failure_joint=3, failure_time=T_F, detection_delay=DELAY)


def _run(controller: str = "step_locked", scenario: str = "A2", **kw):
    return run_scenario(scenario, controller=controller, rate=RATE, duration=5.0,
                        realism=dict(FAIL, **kw.pop("realism", {})), **kw)


def test_step_full_is_law_44_on_every_joint(arm3_symbolic, rng):
    """The generated fully actuated step equals the plain NumPy observer + law 44 with every
    joint active (M0 = B⁻¹), on SymPy-evaluated B and n."""
    model = load_model("arm3")
    dyn = symbolic_dynamics(arm3_symbolic, model.params)
    entry = model.controllers["step_full"]
    m = model.m
    assert entry.assumes == "full" and entry.reference_size == m
    for _ in range(20):
        x = dict(t=float(rng.uniform(0, 2)), q=rng.uniform(-np.pi, np.pi, m),
                 qd=rng.uniform(-3, 3, m), state=rng.uniform(-2, 2, 2 * m),
                 q_ref=rng.uniform(-1, 1, m), qd_ref=rng.uniform(-6, 6, m),
                 qdd_ref=rng.uniform(-40, 40, m), e0=rng.uniform(-1, 1, m),
                 gains=gain_vector(model, "step_full"), params=model.params.copy(), dt=1e-3)
        B, nb = dyn(x["q"], x["qd"])
        ref = law44_step(np.linalg.inv(B), nb, tuple(range(m)), x,
                         dict(zip(entry.gain_vector, x["gains"], strict=True)))
        u, state_next, diag, fault = model.output_buffers("step_full")
        model.kernels.step_full(*(x[k] for k in ("t", "q", "qd", "state", "q_ref", "qd_ref",
                                                  "qdd_ref", "e0", "gains", "params", "dt")),
                                u, state_next, diag, fault)
        assert fault[0] == 0
        np.testing.assert_allclose(u, ref["u"], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(state_next, ref["state_next"], rtol=1e-10, atol=1e-10)


def test_the_brake_locks_the_failed_joint_without_a_jump():
    run = _run()
    tr = run.traj
    assert run.plant == "locked"  # a failure with a brake: the locked plant from then on
    q3, qd3 = tr.q[:, 2], tr.qd[:, 2]
    # before: the fully actuated law holds joint 3 near q0 while it moves a little
    assert np.ptp(q3[:K_F]) > 1e-6 and np.abs(q3[:K_F] - 1.0).max() < 0.05
    # at t_f the brake stops it: velocity 0 from then on, position continuous and then fixed
    assert qd3[K_F - 1] != 0.0 and np.all(qd3[K_F:] == 0.0)
    # the last sample's motion is what the velocities of the samples around it give (1 ms)
    assert abs(q3[K_F] - q3[K_F - 1]) <= 1e-3 * np.abs(qd3[K_F - 3:K_F]).max() * 1.5
    assert np.all(q3[K_F:] == q3[K_F])
    assert np.all(np.abs(np.diff(tr.q[:, :2], axis=0)) < 0.05)  # no jump in any joint


def test_the_runs_own_law_takes_over_after_the_detection_delay():
    run = _run()
    tr = run.traj
    rcond = tr.block("rcond")[:, 0]
    assert np.all(rcond[:K_SW] == 0.0) and np.all(rcond[K_SW:] > 0.0)
    assert np.all(tr.state[:K_SW] == [1.0, 1.0, 0.0, 0.0])  # [δ(0), 0], held until then
    # z(0) = q̇_a + δ(0) measured at the switch, δ(0) = 1 (the scenarios' convention)
    np.testing.assert_array_equal(tr.state[K_SW, :2], tr.qd[K_SW, :2] + 1.0)
    e = np.abs(tr.q[:, :2] - tr.q_ref)
    assert e[-1000:].max() < 2e-3  # law 44 on the locked joint (M0⁻¹ = B_aa) tracks again


def test_the_papers_braked_model_does_not_hold_a_really_locked_joint():
    """law 44 with the paper's M0 (a block of B⁻¹, eqs. 88–91) after a real lock: the mismatch
    exceeds what the observer absorbs (docs/campaigns.md)."""
    tr = _run("step").traj
    e = np.abs(tr.q[:, :2] - tr.q_ref)
    assert e[-1000:].max() > 0.1


def test_without_a_brake_the_failed_joint_goes_free_under_law_58():
    run = _run("step_free", scenario="B")
    tr = run.traj
    assert run.plant == "free"
    assert np.abs(tr.qd[K_F + 10:, 2]).max() > 1e-3  # free: it moves
    assert np.all(tr.block("rcond")[:K_SW, 0] == 0.0) and tr.block("rcond")[K_SW, 0] > 0


def test_a_batch_of_failure_runs_equals_the_single_runs():
    one = _run(realism=dict(noise_q=1e-4, seed=5))
    batch = simulate_batch("A2", runs=1, controller="step_locked", rate=RATE, duration=5.0,
                           realism=dict(FAIL, noise_q=1e-4), seeds=[5])
    e = one.traj.q[:, :2] - one.traj.q_ref
    late = one.traj.t >= one.traj.t[-1] / 2
    np.testing.assert_allclose(batch.rms_error[0], np.sqrt((e[late] ** 2).mean(axis=0)),
                               rtol=1e-9)
    np.testing.assert_array_equal(batch.max_abs_u[0], np.abs(one.traj.u).max(axis=0))


@pytest.mark.parametrize("options, words", [
    (dict(failure_joint=2, failure_time=1.0), ["failure_joint = 2", "[3]"]),
    (dict(failure_joint=3), ["failure_joint and failure_time"]),
    (dict(failure_joint=3, failure_time=0.0), ["failure_time = 0.0"]),
    (dict(failure_joint=3, failure_time=7.0), ["failure_time = 7.0", "5 s"]),
    (dict(failure_joint=3, failure_time=1.0, detection_delay=-1.0), ["detection_delay"]),
])
def test_bad_failure_options_are_refused_by_name(options, words):
    with pytest.raises(RealismError) as err:
        run_scenario("A2", rate=RATE, duration=5.0, realism=options)
    for w in words:
        assert w in str(err.value)


def test_the_fully_actuated_law_alone_is_refused_with_a_pointer():
    with pytest.raises(ValueError, match="before an actuator fails"):
        run_scenario("A2", controller="step_full", rate=RATE, duration=1.0)
