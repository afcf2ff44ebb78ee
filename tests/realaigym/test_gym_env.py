"""The Gymnasium environments: Gymnasium's own checker, DFKI's plant under the same torques, the
vector environment equal to its single copies, and next-step autoreset."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.gym_env import DoublePendulumEnv, DoublePendulumVectorEnv
from tests.helpers.dfki import dfki


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_gymnasiums_checker_passes_with_every_perturbation_on(robot):
    env = DoublePendulumEnv(robot, meas_noise=0.2, u_noise=0.5, response=0.5, delay=0.01,
                            perturbation=True, max_steps=400)
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_the_environment_moves_as_dfkis_plant_under_the_same_torques(robot):
    dfki()
    from double_pendulum.simulation.simulation import Simulator

    from ftsm_fast.testing.dfki import dfki_plant

    p = P.leaderboard_plant(robot).replace(b=(0.02, -0.01), cf=(0.05, 0.1), Ir=5e-5)
    env = DoublePendulumEnv(robot, p, max_steps=600)
    env.reset(seed=0)
    sim = Simulator(dfki_plant(p))
    sim.set_state(0.0, np.zeros(4))
    actuated = 1 - P.check_robot(robot)
    actions = np.sin(np.arange(600) * 0.02) * 0.9
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(np.array([a], np.float32))
        tau = np.zeros(2)
        tau[actuated] = float(np.float32(a)) * 6.0
        sim.step(tau, P.DT)
        np.testing.assert_allclose(env.state, sim.x, rtol=0, atol=1e-9)
    assert truncated and not terminated
    assert np.ptp(sim.x[:2]) > 0  # it moved


def test_the_vector_environment_steps_as_its_copies_and_resets_on_the_next_step():
    n, steps = 4, 30
    vec = DoublePendulumVectorEnv(n, "pendubot", max_steps=steps, u_noise=0.3)
    obs, _ = vec.reset(seed=11)
    assert obs.shape == (n, 4) and vec.action_space.shape == (n, 1)
    rng = np.random.default_rng(2)
    for _ in range(steps):
        obs, rew, term, trunc, _ = vec.step(rng.uniform(-1, 1, (n, 1)))
        assert obs.dtype == np.float32 and rew.shape == (n,)
    assert trunc.all() and not term.any()
    states = vec._b.states[:, steps].copy()
    assert len({tuple(s) for s in states}) == n  # each copy drew its own torque noise
    obs, rew, term, trunc, _ = vec.step(np.zeros((n, 1)))  # the autoreset step
    assert np.all(rew == 0) and not trunc.any()
    np.testing.assert_allclose(obs, np.tile([-1.0, -1.0, 0.0, 0.0], (n, 1)), atol=1e-7)
    free = DoublePendulumVectorEnv(2, "acrobot", max_steps=50)
    single = DoublePendulumEnv("acrobot", max_steps=50)
    free.reset(seed=0)
    single.reset(seed=0)
    for _ in range(50):
        o2, *_ = free.step(np.full((2, 1), 0.4))
        o1, *_ = single.step(np.array([0.4], np.float32))
    np.testing.assert_allclose(o2[0], o1, atol=1e-6)
    with pytest.raises(TypeError, match="delya"):
        DoublePendulumVectorEnv(2, delya=0.01)
