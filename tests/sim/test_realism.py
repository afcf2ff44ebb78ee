"""Each realism option of the compiled loop does what it says, measured back from the recorded
signals; all off, the loop is the ideal one; a payload is a point mass at the tip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftsm_fast.core.loader import load_model
from ftsm_fast.sim.experiments import run_scenario, simulate_batch
from ftsm_fast.sim.realism import (
    RealismError,
    add_payload,
    draw_parameters,
    mass_parameters,
    realism,
    run_seeds,
    spread_table,
)

DT = 1e-3  # 1 kHz: the campaigns' rate
SHORT = dict(rate=1000.0, duration=1.0)


def _run(**real):
    return run_scenario("A2", realism=real, **SHORT)


@pytest.fixture(scope="module")
def ideal():
    return _run()


def test_all_options_off_is_the_ideal_loop(ideal):
    explicit = _run(torque_limit=None, lag=0.0, noise_q=0.0, noise_qd=0.0, quantization=0.0,
                    delay=0, velocity="direct", seed=123)
    np.testing.assert_array_equal(explicit.traj.q, ideal.traj.q)
    np.testing.assert_array_equal(explicit.traj.u, ideal.traj.u)
    # the controller saw the plant's own state, and the actuators applied its command
    np.testing.assert_array_equal(ideal.traj.y, np.hstack([ideal.traj.q, ideal.traj.qd]))
    np.testing.assert_array_equal(ideal.traj.u, ideal.traj.u_cmd)


def test_torque_limit_bounds_the_applied_torque(ideal):
    limit = [300.0, 150.0]
    assert np.any(np.abs(ideal.traj.u_cmd) > 300.0)  # the ideal loop asks for more
    run = _run(torque_limit=limit)
    assert np.all(np.abs(run.traj.u) <= np.array(limit))
    # saturated exactly where the command exceeds the limit, untouched elsewhere
    sat = np.clip(run.traj.u_cmd, -np.array(limit), np.array(limit))
    np.testing.assert_array_equal(run.traj.u, sat)
    assert np.any(np.abs(run.traj.u) == np.array(limit))


def test_noise_sigma_is_measured_back():
    run = _run(noise_q=1e-3, noise_qd=2e-2, seed=7)
    m = run.model.m
    err_q = run.traj.y[:, :m] - run.traj.q
    err_qd = run.traj.y[:, m:] - run.traj.qd
    n = err_q.size
    # the sample σ of n normal draws lies within 4 standard errors (σ/√(2n)) of σ
    for err, sigma in ((err_q, 1e-3), (err_qd, 2e-2)):
        assert abs(err.std() - sigma) < 4 * sigma / math.sqrt(2 * n)
        assert abs(err.mean()) < 4 * sigma / math.sqrt(n)


def test_same_seed_same_noise_other_seed_other_noise():
    a, b, c = (_run(noise_q=1e-3, seed=s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a.traj.y, b.traj.y)
    assert not np.array_equal(a.traj.y, c.traj.y)


def test_quantization_rounds_to_the_encoder_grid(ideal):
    step = 2 * math.pi / 4096  # a 12-bit encoder
    run = _run(quantization=step)
    m = run.model.m
    ticks = run.traj.y[:, :m] / step
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)
    assert np.all(np.abs(run.traj.y[:, :m] - run.traj.q) <= step / 2 * (1 + 1e-9))


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_feeds_the_measurement_of_k_samples_ago(delay):
    run = _run(delay=delay)
    y, m = run.traj.y, run.model.m
    # what the controller sees at sample k is the plant at sample k − delay (sample 0 before)
    np.testing.assert_array_equal(y[delay:, :m], run.traj.q[:-delay])
    np.testing.assert_array_equal(y[delay:, m:], run.traj.qd[:-delay])
    np.testing.assert_array_equal(y[:delay, :m], np.repeat(run.traj.q[:1], delay, axis=0))


def test_velocity_by_backward_difference_of_the_measured_q():
    step = 1e-4
    run = _run(velocity="difference", quantization=step)
    y, m = run.traj.y, run.model.m
    np.testing.assert_allclose(y[1:, m:], np.diff(y[:, :m], axis=0) / DT, rtol=1e-12,
                               atol=1e-9)
    np.testing.assert_array_equal(y[0, m:], run.traj.qd[0])


def test_actuator_lag_is_a_sampled_first_order_filter():
    tau = 5e-3
    run = _run(lag=tau)
    u, cmd = run.traj.u, run.traj.u_cmd
    a = 1 - math.exp(-DT / tau)
    np.testing.assert_allclose(u[0], a * cmd[0], rtol=1e-12)
    np.testing.assert_allclose(u[1:], u[:-1] + a * (cmd[1:] - u[:-1]), rtol=1e-10, atol=1e-9)


def test_batch_runs_equal_single_runs_with_the_same_seed():
    model = load_model("arm3")
    real = dict(noise_q=5e-4, delay=1, torque_limit=400.0)
    seeds = [11, 12, 13]
    batch = simulate_batch("A2", runs=3, realism=real, seeds=seeds, threads=2, **SHORT)
    for r, seed in enumerate(seeds):
        one = run_scenario("A2", realism=dict(real, seed=seed), **SHORT)
        e = one.traj.q[:, list(model.active)] - one.traj.q_ref
        late = one.traj.t >= one.traj.t[-1] / 2
        np.testing.assert_allclose(batch.rms_error[r], np.sqrt((e[late] ** 2).mean(axis=0)),
                                   rtol=1e-9)
        np.testing.assert_array_equal(batch.max_abs_u[r], np.abs(one.traj.u).max(axis=0))


@pytest.mark.parametrize("options, words", [
    (dict(torque_limit=-1.0), ["torque_limit[0]"]),
    (dict(torque_limit=[1.0]), ["torque_limit", "2 active joints"]),
    (dict(torque_limit="effort"), ["effort", "joint(s) [1, 2]"]),
    (dict(lag=float("nan")), ["lag"]),
    (dict(noise_q=-1e-3), ["noise_q"]),
    (dict(delay=1.5), ["delay"]),
    (dict(delay=10_000), ["delay"]),
    (dict(velocity="kalman"), ["velocity", "difference"]),
    (dict(velocity="difference", noise_qd=1e-3), ["noise_qd", "direct"]),
    (dict(seed=-1), ["seed"]),
])
def test_bad_realism_options_are_refused_by_name(options, words):
    with pytest.raises(RealismError) as err:
        realism(load_model("arm3"), **options)
    for w in words:
        assert w in str(err.value)


def test_effort_limits_come_from_the_robot_file():
    ur5 = load_model("ur5")
    limits = realism(ur5, torque_limit="effort").u_limit
    efforts = [ur5.manifest["joints"][i]["effort"] for i in ur5.active]
    np.testing.assert_array_equal(limits, efforts)
    assert efforts[0] == 150.0  # ur5_robot.urdf: shoulder_pan_joint effort="150.0"


def _tip_jacobian(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Planar position Jacobian (2, m) of the tip of the last link, from its kinematics."""
    angles = np.cumsum(q)
    J = np.zeros((2, len(q)))
    for j in range(len(q)):
        J[0, j] = -np.sum(a[j:] * np.sin(angles[j:]))
        J[1, j] = np.sum(a[j:] * np.cos(angles[j:]))
    return J


def test_payload_is_a_point_mass_at_the_tip(rng):
    """B and g with a payload mp equal B + mp JᵀJ and g + mp g0 Jᵀ ŷ of the tip's Jacobian
    (a route that never recombines link parameters)."""
    model = load_model("arm3")
    names = model.param_names
    mp = 2.5
    heavy = load_model("arm3", params=dict(zip(names, add_payload(model, model.params, mp),
                                               strict=True)))
    a = np.array([model.params[names.index(f"a{i}")] for i in (1, 2, 3)])
    g0 = model.params[names.index("g0")]
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        J = _tip_jacobian(a, q)
        np.testing.assert_allclose(heavy.mass_matrix(q), model.mass_matrix(q) + mp * J.T @ J,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(heavy.gravity(q), model.gravity(q) + mp * g0 * J[1],
                                   rtol=1e-12, atol=1e-12)


def test_draws_are_within_the_spread_and_shared_by_every_controller():
    model = load_model("arm3")
    table = spread_table(model, {"masses": 0.3, "m_l3": 0.1}, "uniform")
    assert set(table) == set(mass_parameters(model))
    assert table["m_l3"] == 0.1 and table["m_l1"] == 0.3
    draws = np.array([draw_parameters(model, table, "uniform", run_seeds(5, i)[0])
                      for i in range(200)])
    ratio = draws / model.params
    for p, name in enumerate(model.param_names):
        spread = table.get(name, 0.0)
        assert np.all(np.abs(ratio[:, p] - 1) <= spread + 1e-15), name
        if spread:
            assert np.ptp(ratio[:, p]) > spread  # the draws do spread
    # the generator of run i depends on (seed, i) only
    again = draw_parameters(model, table, "uniform", run_seeds(5, 17)[0])
    np.testing.assert_array_equal(again, draws[17])
    assert run_seeds(5, 17)[1] != run_seeds(5, 18)[1] != run_seeds(6, 18)[1]
    # at another spread the same run draws the same ν: its deviations scale with the spread
    half = spread_table(model, {"masses": 0.15, "m_l3": 0.05}, "uniform")
    drawn = draw_parameters(model, half, "uniform", run_seeds(5, 17)[0])
    np.testing.assert_allclose(drawn / model.params - 1, (draws[17] / model.params - 1) / 2,
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("spreads, dist, words", [
    ({"m_l9": 0.1}, "uniform", ["m_l9", "unknown"]),
    ({"masses": 1.0}, "uniform", ["masses", "< 1"]),
    ({"masses": 0.5}, "normal", ["masses"]),
    ({"g0": -0.1}, "uniform", ["g0"]),
    ({"masses": 0.1}, "cauchy", ["distribution", "cauchy"]),
])
def test_bad_spreads_are_refused_by_name(spreads, dist, words):
    with pytest.raises(RealismError) as err:
        spread_table(load_model("arm3"), spreads, dist)
    for w in words:
        assert w in str(err.value)


def test_every_reader_of_realism_options_reads_the_one_table():
    """The realism options were written four times (realism()'s keywords, the failure options,
    a campaign's [realism] fields, the command line's flags); each now reads one table."""
    import inspect

    from ftsm_fast.__main__ import build_parser
    from ftsm_fast.campaign.spec import REALISM_FIELDS
    from ftsm_fast.sim.commands import REALISM_FLAGS
    from ftsm_fast.sim.realism import FAILURE_OPTIONS, REALISM_OPTIONS, SENSOR_OPTIONS, realism

    keywords = [k for k, p in inspect.signature(realism).parameters.items()
                if p.kind is p.KEYWORD_ONLY]
    assert tuple(keywords) == SENSOR_OPTIONS
    assert REALISM_OPTIONS == SENSOR_OPTIONS + FAILURE_OPTIONS == REALISM_FLAGS
    assert REALISM_FIELDS == tuple(k for k in REALISM_OPTIONS if k != "seed")
    simulate = build_parser().subcommands["simulate"]
    flags = {a.dest for a in simulate._actions}
    assert set(REALISM_OPTIONS) <= flags
