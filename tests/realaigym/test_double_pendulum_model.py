"""Our generated double pendulum equals DFKI's DoublePendulumPlant (its own formulas, derived by
DFKI, not by us): B, n and the protocol plant's forward dynamics at random states, for the
nominal set and every value the leaderboard's model criterion sweeps (negative b and cf, Ir up
to 1e-4, centres of mass moved)."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.core.loader import load_model
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import Q1_OFFSET, read_parameters
from ftsm_fast.describe.spec import spec_from_dict
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.benchmark import plant_setup
from ftsm_fast.realaigym.controllers import model_of
from ftsm_fast.realaigym.engine import _rhs
from ftsm_fast.testing.dfki import dfki_plant
from tests.helpers.dfki import dfki


def _plants(robot):
    nominal = P.leaderboard_plant(robot)
    yield "nominal", nominal
    yield "model 1.0 as identified", read_parameters(P.NOMINAL_FILE)
    for name, values in P.sweeps(nominal).items():
        if name.startswith("model."):
            for v in values:
                yield f"{name}={v:.6g}", P.varied(nominal, name[6:], v)


def _close(a, b, what):
    scale = max(np.max(np.abs(b)), 1e-300)
    assert np.max(np.abs(np.asarray(a) - b)) <= 1e-12 * scale, (what, a, b)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_mass_matrix_bias_and_forward_dynamics_equal_dfkis_plant_over_every_swept_value(robot):
    dfki()
    model = model_of(robot)
    kernels = model.kernels
    rng = np.random.default_rng(7)
    checked = 0
    for label, p in _plants(robot):
        ours = plant_setup(model, p)
        theirs = dfki_plant(p, P.PLANT_GEAR_RATIO)
        params = np.array(p.replace(gr=P.PLANT_GEAR_RATIO).planar_values())
        for _ in range(5):
            x = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.uniform(-8, 8, 2)])
            tau = rng.uniform(-6, 6, 2)
            q = np.array([x[0] + Q1_OFFSET, x[1]])
            B = np.zeros(4)
            kernels.mass_matrix(q, params, B)
            _close(B.reshape(2, 2), theirs.mass_matrix(x), f"B {label}")
            n = np.zeros(2)
            kernels.bias(q, x[2:].copy(), params, n)
            _close(n, theirs.coriolis_matrix(x) @ x[2:] - theirs.gravity_vector(x),
                   f"n {label}")
            out, scratch = np.zeros(4), np.zeros((2, 4))
            _rhs(x, tau, ours, kernels.forward_dynamics_lumped, scratch[0, :2], scratch[0, 2:],
                 scratch[1, :2], scratch[1, 2:], out)
            _close(out, theirs.rhs(0.0, x, tau), f"forward dynamics {label}")
            checked += 1
    assert checked == 5 * (2 + 210)


def test_the_embedded_pendubot_and_acrobot_are_the_leaderboards_plant_written_by_the_writer():
    from ftsm_fast.describe.descriptions import ROBOTS_DIR

    for robot in ("pendubot", "acrobot"):
        assert (ROBOTS_DIR / f"{robot}.toml").read_text() == P.robot_file(robot)
        model = load_model(robot)
        assert list(model.passive) == [{"pendubot": 1, "acrobot": 0}[robot]]


def test_a_parameter_file_with_a_bad_field_names_the_file_field_and_value(tmp_path):
    good = P.NOMINAL_FILE.read_text()
    for text, words in ((good.replace("m1: ", "m1: -"), ("m1", "-0.52")),
                        (good + "gr2: 6\n", ("unknown field 'gr2'",)),
                        (good.replace("cf2: 0.12\n", ""), ("missing field 'cf2'",)),
                        ("- 1\n- 2\n", ("must map",)),
                        ("m1: [\n", ("not YAML",))):
        path = tmp_path / "model_parameters.yml"
        path.write_text(text)
        with pytest.raises(SpecError) as err:
            read_parameters(path)
        assert str(path) in str(err.value)
        for w in words:
            assert w in str(err.value)


def test_a_centroidal_inertia_below_zero_is_refused_as_a_description_but_simulated_as_a_sweep():
    nominal = P.leaderboard_plant("pendubot")
    heavy = P.varied(nominal, "m1r1", 1.25 * nominal.m[0] * nominal.r[0])
    assert heavy.centroidal_inertia(0) < 0  # the protocol's own sweep point
    with pytest.raises(SpecError, match="I1"):
        heavy.description("pendubot")
    assert np.all(np.isfinite(plant_setup(model_of("pendubot"), heavy).lumped))


def test_the_planar_description_accepts_a_motorless_joint_and_a_reversed_rotor_only():
    data = nominal_description = P.leaderboard_plant("acrobot").description("acrobot")
    spec = spec_from_dict(data, "<acrobot>")
    assert spec.links[1].k_r == -6.0 and spec.links[0].m_m == 0.0
    for field, value in (("m_l", 0.0), ("a", -0.2), ("I_m", -1e-5), ("m_m", -0.1)):
        bad = {**nominal_description, "link": [dict(nominal_description["link"][0],
                                                     **{field: value}),
                                               nominal_description["link"][1]]}
        with pytest.raises(SpecError, match=field):
            spec_from_dict(bad, "<bad>")
