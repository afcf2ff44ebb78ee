"""A real-time step never raises and never emits NaN: bad inputs give a fault code and a safe
command (u = 0, observer state held) in both the Numba and the CasADi/C kernels."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.core.gains import gain_vector
from tests.helpers.step_reference import random_step_inputs
from tests.helpers.steps import STEP_INPUTS, run_casadi_step, run_numba_step

FAULT_NONFINITE_INPUT, FAULT_ILL_CONDITIONED, FAULT_NONFINITE_OUTPUT, FAULT_BAD_VALUE = 1, 2, 3, 5


@pytest.fixture(scope="module")
def models():
    return load_model("arm3"), load_model("arm3", backend="casadi")


def both(models, x):
    nb, ca = models
    a, b = run_numba_step(nb, x), run_casadi_step(ca, x)
    b["fault"] = int(b["fault"][0])
    return a, b


def with_value(x: dict, field: str, index: int | None, value: float) -> dict:
    """The inputs with ``x[field]`` (or its entry ``index``) set to ``value``."""
    if index is None:
        x[field] = value
    else:
        x[field] = x[field].copy()
        x[field][index] = value
    return x


def assert_safe(out, x, code):
    assert out["fault"] == code
    assert np.all(out["u"] == 0.0)
    held = np.where(np.isfinite(x["state"]), x["state"], 0.0)
    assert np.array_equal(out["state_next"], held)
    assert np.all(np.isfinite(out["diag"]))


@pytest.mark.parametrize("field, index, value", [
    ("q", 0, np.nan), ("qd", 1, np.inf), ("state", 2, -np.inf), ("q_ref", 1, np.nan),
    ("gains", 0, np.nan), ("params", 2, np.inf), ("t", None, np.nan), ("dt", None, np.inf),
])
def test_non_finite_input_gives_fault_and_safe_command(models, rng, field, index, value):
    x = with_value(random_step_inputs(rng, models[0]), field, index, value)
    for out in both(models, x):
        assert_safe(out, x, FAULT_NONFINITE_INPUT)


def test_ill_conditioned_M0_gives_fault(models, rng):
    nb = models[0]
    x = random_step_inputs(rng, nb)
    p = dict(zip(nb.param_names, nb.params, strict=True))
    # a heavy first link and a nearly massless, inertia-free second link: cond(M0) ~ 1e15
    p.update({"m_l1": 1e6, "I_l1": 1e6, "m_l2": 1e-9, "I_l2": 1e-9, "I_m2": 1e-9, "m_m2": 1e-9,
              "m_l3": 1e-9, "I_l3": 1e-9, "I_m3": 1e-9, "m_m3": 1e-9})
    x["params"] = np.array([p[k] for k in nb.param_names])
    for out in both(models, x):
        assert_safe(out, x, FAULT_ILL_CONDITIONED)


def test_non_finite_output_gives_fault(models, rng):
    # finite inputs whose command overflows: an acceleration demand of 1e308 rad/s² times M0⁻¹
    x = random_step_inputs(rng, models[0])
    x["qdd_ref"] = np.full(2, 1e308)
    for out in both(models, x):
        assert_safe(out, x, FAULT_NONFINITE_OUTPUT)


@pytest.mark.parametrize("field, index, value", [
    ("gains", 0, -1.0),        # eps0 > 0
    ("gains", 2, 50.0),        # alpha1 < eps1
    ("gains", 5, 0.5),         # 1 < gamma_p <= 2
    ("gains", 8, 7.0),         # delta_dot_mode 0 or 1
    ("gains", 8, 0.5),
    ("params", 2, -10.0),      # m_l1 > 0
    ("params", 21, -9.81),     # g0 >= 0
    ("dt", None, 0.0),         # dt > 0
    ("dt", None, -1e-4),
])
def test_a_gain_parameter_or_dt_out_of_range_gives_fault_5(models, rng, field, index, value):
    x = with_value(random_step_inputs(rng, models[0]), field, index, value)
    for out in both(models, x):
        assert_safe(out, x, FAULT_BAD_VALUE)


def test_law31_exponents_must_be_odd_denominator_rationals_in_the_kernel(models, rng):
    nb = models[0]
    names = nb.controllers["law31"].gain_vector
    for slot, value in (("gamma_den", 2.0), ("gamma_num", 5.5), ("eta_den", 0.0),
                        ("gamma_num", 7.0)):  # 7/3 > 2
        x = random_step_inputs(rng, nb)
        x["gains"] = gain_vector(nb, "law31")
        x["gains"][names.index(slot)] = value
        u, state, diag, fault = nb.output_buffers("law31")
        nb.kernels.law31(*[x[k] for k in STEP_INPUTS], u, state, diag, fault)
        res = models[1].kernel("law31").call({k: x[k] for k in STEP_INPUTS})
        assert fault[0] == int(np.asarray(res["fault"]).ravel()[0]) == FAULT_BAD_VALUE, slot


def test_free_step_fault_and_normal_operation(rng):
    nb = load_model("arm3")
    ca = load_model("arm3", backend="casadi")
    g = gain_vector(nb, "step_free")
    x = dict(t=0.3, q=rng.uniform(-1, 1, 3), qd=rng.uniform(-1, 1, 3), state=np.array([0.2]),
             q_ref=rng.uniform(-1, 1, 3), qd_ref=rng.uniform(-1, 1, 3),
             qdd_ref=rng.uniform(-1, 1, 3), e0=rng.uniform(-1, 1, 3), gains=g,
             params=nb.params.copy(), dt=1e-3)
    order = [a["name"] for a in nb.arguments("step_free") if a["kind"] in ("in", "scalar")]
    for bad in (None, "q"):
        y = dict(x)
        if bad:
            y[bad] = np.array([np.nan, 0.0, 0.0])
        u, h1n, diag, fault = nb.output_buffers("step_free")
        nb.kernels.step_free(*[y[k] for k in order], u, h1n, diag, fault)
        res = ca.kernel("step_free").call({k: y[k] for k in order})
        assert int(fault[0]) == int(res["fault"][0]) == (FAULT_NONFINITE_INPUT if bad else 0)
        assert np.allclose(u, np.array(res["u"]).ravel(), rtol=1e-12, atol=1e-12)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(diag))
        if not bad:
            assert h1n[0] > y["state"][0]  # ĥ̇1 = k4 ‖σ3‖ > 0
