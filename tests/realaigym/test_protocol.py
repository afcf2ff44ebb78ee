"""The protocol's facts against DFKI's own files and code: the sweeps equal the published
entries' benchmark_parameters.yml, a seed draws DFKI's perturbation profile, the clock, the
delays and the success check are DFKI's."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from ftsm_fast.realaigym import protocol as P
from tests.helpers.dfki import dfki, shared

ENTRY = {"pendubot": "ilqr_tvlqr_lqr", "acrobot": "ilqr_tvlqr"}


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_the_sweeps_and_settings_are_those_the_published_entry_was_scored_with(robot):
    published = yaml.safe_load(shared("leaderboard_results", robot, ENTRY[robot],
                                      "benchmark_parameters.yml").read_text())
    sw = P.sweeps(P.leaderboard_plant(robot))
    for name in P.MODEL_PARAMETERS:
        np.testing.assert_allclose(sw[f"model.{name}"], published["modelpar_var_lists"][name],
                                   rtol=1e-15, atol=0)
    for ours, theirs in (("measurement_noise", "meas_noise_sigma_list"),
                         ("u_noise", "u_noise_sigma_list"), ("u_responsiveness", "u_responses"),
                         ("delay", "delays")):
        np.testing.assert_allclose(sw[ours], published[theirs], rtol=1e-15, atol=0)
    assert tuple(published["mpar_vars"]) == P.MODEL_PARAMETERS
    assert published["dt"] == P.DT and published["t_final"] == P.T_FINAL
    assert tuple(published["x0"]) == P.X0 and tuple(published["goal"]) == P.GOAL
    assert tuple(published["epsilon"]) == P.EPSILON and published["check_only_final_state"]
    assert published["repetitions"] == P.REPETITIONS
    assert published["meas_noise_mode"] == "vel" and published["delay_mode"] == "posvel"
    for key in ("repetitions", "min_t_dist", "sigma_minmax", "amp_minmax"):
        theirs = published[{"repetitions": "perturbation_repetitions",
                            "min_t_dist": "perturbation_min_t_dist",
                            "sigma_minmax": "perturbation_sigma_minmax",
                            "amp_minmax": "perturbation_amp_minmax"}[key]]
        assert tuple(np.atleast_1d(theirs)) == tuple(np.atleast_1d(P.PERTURBATION[key]))
    assert published["perturbations_per_joint"] == P.PERTURBATION["per_joint"]


def test_the_protocol_has_the_leaderboards_722_simulations_each_with_its_own_seed():
    cases = P.cases(P.leaderboard_plant("pendubot"))
    counts = {c: sum(k.criterion == c for k in cases) for c in P.CRITERIA}
    assert counts == {"model": 210, "measurement_noise": 210, "u_noise": 210,
                      "u_responsiveness": 21, "delay": 21, "perturbation": 50}
    assert len({k.seed for k in cases}) == 722 and len({k.case_id for k in cases}) == 722
    # a subset draws what the full protocol draws
    some = P.cases(P.leaderboard_plant("pendubot"), ("perturbation",))
    assert some == [k for k in cases if k.criterion == "perturbation"]
    assert P.cases(P.leaderboard_plant("pendubot"), base_seed=1)[0].seed != cases[0].seed


def test_a_seed_draws_dfkis_perturbation_profile():
    dfki()
    from double_pendulum.simulation.perturbations import get_random_gauss_perturbation_array

    for seed in (0, 1, 12345):
        ours, pulses = P.perturbation_profile(np.random.RandomState(seed))
        np.random.seed(seed)
        theirs, mu, sigma, amp = get_random_gauss_perturbation_array(
            P.T_FINAL, P.DT, P.PERTURBATION["per_joint"], P.PERTURBATION["min_t_dist"],
            list(P.PERTURBATION["sigma_minmax"]), list(P.PERTURBATION["amp_minmax"]))
        np.testing.assert_array_equal(ours, theirs)
        np.testing.assert_array_equal(pulses["mu"], mu)
        np.testing.assert_array_equal(pulses["amplitude"], amp)
        assert np.all(np.abs(amp) >= 0.5) and np.all(np.abs(amp) <= 5.0)


def test_the_clock_and_the_delays_follow_dfkis_float_arithmetic():
    times = P.clock()
    t, steps = 0.0, 0
    while t < P.T_FINAL:  # DFKI's Simulator.simulate loop, written out
        t += P.DT
        steps += 1
    assert times.size - 1 == steps and times[-1] == t
    delays = np.linspace(0.0, 0.04, 21)
    lags = [P.delay_steps(d) for d in delays]
    assert lags == list(range(21))
    assert P.delay_steps(0.0059999999) == 2  # a truncation, as DFKI's int(delay / dt)


def test_the_success_check_is_dfkis_benchmarkers():
    dfki()
    from double_pendulum.analysis.benchmark import benchmarker

    ben = benchmarker(controller=None, x0=P.X0, dt=P.DT, t_final=P.T_FINAL, goal=P.GOAL,
                      epsilon=list(P.EPSILON), check_only_final_state=True)
    rng = np.random.default_rng(3)
    edge = [np.array([math.pi + 0.35, 0, 0, 0]), np.array([math.pi - 0.3499, 0, 0, 0]),
            np.array([3 * math.pi, 0.2, 0.5, -0.99]), np.array([-math.pi, 2 * math.pi, 0, 0]),
            np.array([math.pi, 0, 1.0, 0])]
    states = edge + [np.array([rng.normal(math.pi, 0.4) + 2 * math.pi * rng.integers(-2, 3),
                               rng.normal(0, 0.4) + 2 * math.pi * rng.integers(-2, 3),
                               rng.normal(0, 1.0), rng.normal(0, 1.0)]) for _ in range(400)]
    flags = [P.success(x) for x in states]
    assert flags == [bool(ben.check_goal_success(np.array([x]))) for x in states]
    assert 50 < sum(flags) < 350  # both outcomes are exercised
