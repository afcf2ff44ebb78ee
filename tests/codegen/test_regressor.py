"""The generated regressor Y(q, q̇, q̈): Y π_std is the model's own inverse dynamics B q̈ + n
(+ friction) at random states and random parameters, in both backends; for spatial chains Y is
Pinocchio's ``computeJointTorqueRegressor`` (same parameter order, same frames); the base
parameters have Pinocchio's rank (Panda 43, UR5 36 inertial) and the planar arm's count by hand;
the base regressor times the manifest's base expressions is Y π."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from codegen.regressor import base_parameters, derive_regressor
from ftsm_fast import load_model
from ftsm_fast.core.standard import CHAIN_FIELDS, PLANAR_FIELDS, random_states, standard_values
from ftsm_fast.describe.chain import SNAP
from ftsm_fast.describe.descriptions import load_spec
from ftsm_fast.describe.spec import uniform_spec
from ftsm_fast.identify.fit import regrouping
from tests.helpers.randoms import random_params
from tests.helpers.spatial import PANDA, UR5, pinocchio_model, random_inertial_params


def _raw_params(model, rng) -> np.ndarray:
    """Random admissible inertial parameters of a built-in model, its geometry as built (the
    planar arm's lengths a_i are parameters; its base parameters' regrouping depends on them)."""
    if model.manifest["family"] == "chain":
        return random_inertial_params(rng, load_spec(model.name))
    p = random_params(rng, model.m)
    built = dict(zip(model.param_names, model.params, strict=True))
    return np.array([built[n] if n[0] == "a" or n == "g0" else p[n] for n in model.param_names])


@pytest.mark.parametrize("backend", ["numba", "casadi"])
@pytest.mark.parametrize("name", ["arm3", "ur5", "panda"])
def test_regressor_times_standard_parameters_is_the_inverse_dynamics(name, backend, rng):
    model = load_model(name, backend=backend)
    for _ in range(3):
        model.params[:] = _raw_params(model, rng)
        fv, fc = rng.uniform(0, 1, model.m), rng.uniform(0, 1, model.m)
        pi = standard_values(model.manifest["family"], model.param_names, model.params,
                             {"fv": fv, "fc": fc})
        states = random_states(model.m, 4, seed=int(rng.integers(1 << 30)))
        Y = model.regressor(states["q"], states["qd"], states["qdd"], vc=0.05)
        for k in range(4):
            q, qd, qdd = states["q"][k], states["qd"][k], states["qdd"][k]
            tau = model.mass_matrix(q) @ qdd + model.bias(q, qd) + fv * qd \
                + fc * np.tanh(qd / 0.05)
            assert np.allclose(Y[k] @ pi, tau, rtol=1e-12, atol=1e-12 * np.abs(tau).max())


@pytest.mark.parametrize("name, urdf", [("ur5", UR5), ("panda", PANDA)])
def test_chain_regressor_is_pinocchios_joint_torque_regressor(name, urdf, rng):
    import pinocchio as pin

    model = load_model(name)
    pm = pinocchio_model(urdf, load_spec(name))
    data = pm.createData()
    names = model.manifest["regressor"]["standard"]
    inertial = [c for c, n in enumerate(names) if n.rstrip("0123456789") in CHAIN_FIELDS[:10]]
    states = random_states(model.m, 5, seed=3)
    Y = model.regressor(states["q"], states["qd"], states["qdd"])
    for k in range(5):
        ref = pin.computeJointTorqueRegressor(pm, data, states["q"][k], states["qd"][k],
                                              states["qdd"][k])
        # the reader folds frame entries within SNAP of 0 and ±1 (the UR5's are 4.9e-12 off);
        # Pinocchio reads them as written
        assert np.allclose(Y[k][:, inertial], ref, rtol=0, atol=SNAP * np.abs(ref).max())


def _pinocchio_rank(urdf, name: str) -> int:
    import pinocchio as pin

    pm = pinocchio_model(urdf, load_spec(name))
    data = pm.createData()
    s = random_states(pm.nq, 30 * pm.nq, seed=11)
    W = np.vstack([pin.computeJointTorqueRegressor(pm, data, s["q"][k], s["qd"][k], s["qdd"][k])
                   for k in range(len(s["q"]))])
    sv = np.linalg.svd(W, compute_uv=False)
    return int(np.sum(sv > 1e-9 * sv[0]))


@pytest.mark.parametrize("name, urdf, count", [("ur5", UR5, 36), ("panda", PANDA, 43)])
def test_chain_base_parameter_count_is_pinocchios_rank(name, urdf, count):
    spec = load_spec(name)
    reg = derive_regressor(spec)
    base = base_parameters(reg, spec.param_values, fields=CHAIN_FIELDS[:10])  # no armature
    assert len(base.names) == _pinocchio_rank(urdf, name) == count


@pytest.mark.parametrize("m", [2, 3])
def test_planar_base_parameter_count_is_the_hand_count(m):
    """Link i's mass acts only through a_{i−1} (it regroups into link i−1's mx and j), so
    the links give 2m (mx_i, j_i). Rotor 1 sits on the base: its k_r² I_m is link 1's j. Rotor
    i ≥ 2 adds I_m θ̇²_{i−1}/2 (link i−1's j), k_r I_m θ̇_{i−1} q̇_i and k_r² I_m q̇_i²/2 — and
    link i's j_i θ̇_i²/2 is the sum of those three: one new direction each. 3m − 1 in all."""
    spec = uniform_spec(m)
    reg = derive_regressor(spec)
    links = base_parameters(reg, spec.param_values, fields=("m", "mx", "j"))
    inertial = base_parameters(reg, spec.param_values, fields=PLANAR_FIELDS)
    assert len(links.names) == 2 * m
    assert len(inertial.names) == 3 * m - 1


@pytest.mark.parametrize("name", ["arm3", "ur5", "panda"])
def test_base_regressor_times_manifest_base_parameters_is_y_pi(name, rng):
    model = load_model(name)
    model.params[:] = _raw_params(model, rng)
    section = model.manifest["regressor"]
    pi = standard_values(model.manifest["family"], model.param_names, model.params,
                         {"fv": rng.uniform(0, 1, model.m), "fc": rng.uniform(0, 1, model.m)})
    values = dict(zip(section["standard"], pi, strict=True))
    beta = np.array([float(sp.sympify(e).subs(values)) for e in section["base_expressions"]])
    assert np.allclose(regrouping(model) @ pi, beta, rtol=1e-8, atol=1e-10)
    states = random_states(model.m, 5, seed=5)
    Y = model.regressor(states["q"], states["qd"], states["qdd"])
    Yb = model.regressor(states["q"], states["qd"], states["qdd"], base=True)
    assert Yb.shape[-1] == len(section["base"]) < Y.shape[-1]
    for k in range(5):
        assert np.allclose(Yb[k] @ beta, Y[k] @ pi, rtol=1e-8, atol=1e-8)
