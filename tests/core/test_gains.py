"""Gain vectors by name: the registry's defaults are the paper's values, and every gain outside
the range its law's proof needs (or not a real number) is refused with a GainError naming it."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.core.gains import GainError, gain_vector, named_gains
from ftsm_fast.core.registry import UnknownController
from ftsm_fast.core.validation import SpecError

#: Transcribed from the paper, Section IV-A (after eq. 91) and IV-B (after eq. 92).
PAPER_IV_A = dict(eta_p=1.0, gamma_p=5 / 3, k1=1.0, k2=0.4, phi=2.0, eps0=2.0, eps1=5.2,
                  alpha1=2.9)
PAPER_IV_B = dict(gamma_pp=9 / 7, k3=5.0, k4=0.1, phi=2.0)


@pytest.fixture(scope="module")
def model():
    return load_model("arm3")


def test_registry_defaults_are_the_papers_section_iv_values(model):
    assert {k: v for k, v in named_gains(model, "step").items() if k in PAPER_IV_A} == PAPER_IV_A
    assert named_gains(model, "step_free") == PAPER_IV_B
    assert named_gains(model, "step")["delta_dot_mode"] == 0.0  # ours: δ̇ := 0


def test_law31_exponents_as_fractions_fill_num_and_den(model):
    g = gain_vector(model, "law31", dict(gamma="5/3", eta=Fraction(3, 5)))
    names = model.controllers["law31"].gain_vector
    assert g[names.index("gamma_num")] == 5 and g[names.index("gamma_den")] == 3
    assert g[names.index("eta_num")] == 3 and g[names.index("eta_den")] == 5


@pytest.mark.parametrize("gamma, eta, match", [("3/2", "3/5", "even denominator"),
                                               ("5/3", "1/2", "even denominator"),
                                               ("7/3", "3/5", r"\(1, 2\]"),
                                               ("5/3", "7/5", r"\(0, 1\]")])
def test_law31_refuses_exponents_without_a_real_power(model, gamma, eta, match):
    with pytest.raises(GainError, match=match):
        gain_vector(model, "law31", dict(gamma=gamma, eta=eta))


@pytest.mark.parametrize("kernel, values, match", [
    ("step", {"eps0": "2"}, "'eps0' must be a number"),
    ("step", {"eps0": True}, "'eps0' must be a number"),
    ("step", {"eps1": -5.0}, r"'eps1' = -5.0 must lie in \(0, ∞\)"),
    ("step", {"alpha1": 50.0}, r"'alpha1' = 50.0 must lie in \(0, eps1 = 5.2\)"),
    ("step", {"alpha1": 5.2}, r"'alpha1' = 5.2 must lie in \(0, eps1 = 5.2\)"),
    ("step", {"gamma_p": 0.5}, r"'gamma_p' = 0.5 must lie in \(1, 2\]"),
    ("step", {"eta_p": 0.0}, r"'eta_p' = 0.0 must lie in \(0, 1\]"),
    ("step", {"k2": 0.0}, r"'k2' = 0.0 must lie in \(0, ∞\)"),
    ("step", {"phi": np.nan}, "'phi' must be finite"),
    ("step", {"delta_dot_mode": 0.5}, r"'delta_dot_mode' = 0.5 must be one of \[0, 1\]"),
    ("step_sat", {"width": 0.0}, r"'width' = 0.0 must lie in \(0, ∞\)"),
    ("step", {"width": 0.1}, r"unknown \['width'\]"),
    ("law31", {"gamma": np.nan}, "'gamma' must be finite"),
    ("law31", {"gamma_num": 5, "gamma_den": 0}, "integer denominator in 1..1000"),
    ("law31", {"gamma": "5/0"}, "'gamma' must be a fraction"),
    ("law31", {"eta": "abc"}, "'eta' must be a fraction"),
    ("step_free", {"k4": np.inf}, "'k4' must be finite"),
    ("step_free", {"k3": -1}, r"'k3' = -1.0 must lie in \(0, ∞\)"),
])
def test_out_of_range_or_non_numeric_gains_are_refused(model, kernel, values, match):
    with pytest.raises(GainError, match=match):
        gain_vector(model, kernel, values)


def test_an_unknown_controller_is_the_registrys_one_error(model):
    """Every route names a controller through the registry: one error type, one wording."""
    with pytest.raises(UnknownController, match=r"model 'arm3' has no controller 'no_such'"
                                                r" \(controllers: step, step_sat"):
        gain_vector(model, "no_such", {})
    with pytest.raises(SpecError):  # and a SpecError, as every invalid argument
        model.controllers["no_such"]


def test_numpy_numbers_are_gains(model):
    g = gain_vector(model, "step", {"eps0": np.float32(3.0), "k1": np.int64(2)})
    names = model.controllers["step"].gain_vector
    assert g[names.index("eps0")] == 3.0 and g[names.index("k1")] == 2.0
    assert g.dtype == np.float64


def test_a_bound_may_name_a_gain_given_in_the_same_call(model):
    """α1 < ε1 is checked against the ε1 of this call, not the default; the vector holds the
    two given values in their slots and the paper's values (Section IV-A) in every other, in
    the kernel's order (eq. 44's gains, then φ and the δ̇ mode)."""
    g = gain_vector(model, "step", {"eps1": 60.0, "alpha1": 50.0})
    want = dict(PAPER_IV_A, eps1=60.0, alpha1=50.0, delta_dot_mode=0.0)
    order = ("eps0", "eps1", "alpha1", "k1", "k2", "gamma_p", "eta_p", "phi", "delta_dot_mode")
    assert model.controllers["step"].gain_vector == order
    assert g.tolist() == [want[k] for k in order]


@pytest.mark.parametrize("values, match", [
    ({"gamma": 1.6667}, "not a fraction p/q with q <= 1000; give it as a fraction"),
    ({"gamma": "7/5", "gamma_num": 5, "gamma_den": 3}, "give 'gamma' or 'gamma_num'"),
    ({"gamma": "1e-1000000"}, "needs a denominator <= 1000"),
    ({"gamma": "5/3" + " " * 100}, "must be a fraction p/q"),
    ({"gamma": "3/1001"}, "needs a denominator <= 1000"),
])
def test_law31_exponents_are_exact_fractions(model, values, match):
    with pytest.raises(GainError, match=match):
        gain_vector(model, "law31", values)
    assert gain_vector(model, "law31", {"gamma": 5 / 3})[5:7].tolist() == [5.0, 3.0]


def test_gain_values_must_be_a_dict(model):
    with pytest.raises(GainError, match="values must be a dict"):
        gain_vector(model, "step", "eps0")
