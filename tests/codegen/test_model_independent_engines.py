"""Our B and n = C q̇ + g against engines that share nothing with our derivation.

Pinocchio (``pin``) and MuJoCo with k_r = 1 (rotor i rigid with link i); for k_r ≠ 1 a
Lagrangian from explicit positions, differentiated by CasADi's AD
(tests/helpers/reference_dynamics).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

from codegen.model import derive
from ftsm_fast import load_model
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.descriptions import load_spec
from ftsm_fast.describe.spec import uniform_spec
from ftsm_fast.embed.mjcf import mujoco_xml
from ftsm_fast.testing.engines import pinocchio_model
from tests.helpers.randoms import random_params, random_state
from tests.helpers.reference_dynamics import lagrangian_dynamics

RTOL = 1e-10


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300)


def pin_B_n(model, q, qd):
    data = model.createData()
    B = pin.crba(model, data, q)
    B = np.triu(B) + np.triu(B, 1).T
    return B, pin.nonLinearEffects(model, data, q, qd)


def mujoco_B_n(xml, q, qd):
    mj = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = q, qd
    mujoco.mj_forward(mj, data)
    B = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, data, B)  # MuJoCo 4 signature (model, data, dst)
    return B, data.qfrc_bias.copy()


def symbolic_B_n(m, params):
    model = derive(uniform_spec(m))
    vals = {s: params[str(s)] for s in model.params}
    syms = list(model.q) + list(model.qd)
    return sp.lambdify(syms, [model.B.subs(vals), model.bias.subs(vals)], "numpy")


def cases(rng):
    spec = load_spec("arm3")
    paper = dict(zip(spec.param_names, spec.param_values, strict=True))
    return [("paper", paper)] + [(f"random{k}", random_params(rng, 3, unit_gear=True))
                                 for k in range(4)]


@pytest.mark.parametrize("engine", ["pinocchio", "mujoco"])
def test_generated_arm3_matches_engine(engine, rng):
    for label, params in cases(rng):
        ours = load_model("arm3", params=params)
        names, values = ours.param_names, ours.params
        if engine == "pinocchio":
            pm = pinocchio_model(3, names, values)

            def ref(q, qd, pm=pm):
                return pin_B_n(pm, q, qd)
        else:
            xml = mujoco_xml(3, names, values)

            def ref(q, qd, xml=xml):
                return mujoco_B_n(xml, q, qd)
        for _ in range(20):
            q, qd = random_state(rng, 3)
            B_ref, n_ref = ref(q, qd)
            assert rel_err(ours.mass_matrix(q), B_ref) < RTOL, (label, q)
            assert rel_err(ours.bias(q, qd), n_ref) < RTOL, (label, q, qd)


@pytest.mark.parametrize("m", [1, 2, 4, 5])
def test_symbolic_m_link_matches_pinocchio_and_mujoco(m, rng):
    params = random_params(rng, m, unit_gear=True)
    spec = uniform_spec(m)
    values = [params[n] for n in spec.param_names]
    ours = symbolic_B_n(m, params)
    pm = pinocchio_model(m, spec.param_names, values)
    xml = mujoco_xml(m, spec.param_names, values)
    for _ in range(10):
        q, qd = random_state(rng, m)
        B, n = (np.array(x, dtype=float) for x in ours(*q, *qd))
        for B_ref, n_ref in (pin_B_n(pm, q, qd), mujoco_B_n(xml, q, qd)):
            assert rel_err(B, B_ref) < RTOL
            assert rel_err(n.ravel(), n_ref) < RTOL


def test_geared_rotors_match_autodiff_lagrangian(rng):
    """k_r ≠ 1: the gyroscopic coupling k_ri I_mi is checked against the AD route."""
    for _ in range(4):
        params = random_params(rng, 3)  # k_r in [1, 100]
        ours = load_model("arm3", params=params)
        ref = lagrangian_dynamics(3, params)
        for _ in range(20):
            q, qd = random_state(rng, 3)
            B_ref, n_ref = ref(q, qd)
            assert rel_err(ours.mass_matrix(q), B_ref) < RTOL
            assert rel_err(ours.bias(q, qd), n_ref) < RTOL


def test_engines_refuse_geared_rotors(rng):
    params = random_params(rng, 3)
    spec = load_spec("arm3")
    values = [params[n] for n in spec.param_names]
    with pytest.raises(SpecError, match="k_r1"):
        pinocchio_model(3, spec.param_names, values)
    with pytest.raises(SpecError, match="k_r1"):
        mujoco_xml(3, spec.param_names, values)
