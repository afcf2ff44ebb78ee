"""The compiled loop's per-joint friction b q̇ + cf atan(100 q̇) (``joint_friction``): the
pendubot tracked with it moves as DFKI's plant with that friction does under the torques the
loop applied; without it, it does not; a bad value names the argument."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.describe.double_pendulum import Q1_OFFSET
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.sim.experiments import run_scenario
from tests.helpers.dfki import dfki

FRICTION = [[0.08, 0.15], [-0.05, 0.1]]


def _dfki_replay(run, friction):
    from double_pendulum.simulation.simulation import Simulator

    from ftsm_fast.testing.dfki import dfki_plant

    p = P.leaderboard_plant("pendubot").replace(b=tuple(f[0] for f in friction),
                                                 cf=tuple(f[1] for f in friction))
    plant = dfki_plant(p, p.gr)
    sim = Simulator(plant=plant)
    q, qd = run.traj.q, run.traj.qd
    sim.set_state(0.0, np.array([q[0, 0] - Q1_OFFSET, q[0, 1], qd[0, 0], qd[0, 1]]))
    dt = run.traj.t[1] - run.traj.t[0]
    ends = []
    for k in range(len(run.traj.t) - 1):
        sim.step(np.array([run.traj.u[k, 0], 0.0]), dt)
        ends.append(sim.x.copy())
    return np.array(ends)


def test_per_joint_friction_moves_the_pendubot_as_dfkis_plant_with_it():
    dfki()
    run = run_scenario("track", model="pendubot", duration=0.3, joint_friction=FRICTION)
    assert run.settings["joint_friction"] == FRICTION
    ours = np.column_stack([run.traj.q[1:, 0] - Q1_OFFSET, run.traj.q[1:, 1],
                            run.traj.qd[1:, 0], run.traj.qd[1:, 1]])
    np.testing.assert_allclose(ours, _dfki_replay(run, FRICTION), rtol=0, atol=1e-9)
    frictionless = _dfki_replay(run, [[0.0, 0.0], [0.0, 0.0]])
    assert np.max(np.abs(ours - frictionless)) > 1e-4  # the friction is felt


@pytest.mark.parametrize("bad", [[[0.1, 0.2]], [[0.1, 0.2], [0.3, float("nan")]], "strong"])
def test_a_bad_joint_friction_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="joint_friction"):
        run_scenario("track", model="pendubot", duration=0.01, joint_friction=bad)
