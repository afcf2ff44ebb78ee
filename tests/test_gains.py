"""Gain vectors by name; law 31's exponents are refused where the real power is undefined."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.gains import GainError, gain_vector

LAW31 = dict(eps0=2.0, eps1=5.2, alpha1=2.9, mu1=1.0, mu2=0.4, phi=2.0, delta_dot_mode=0.0)


def test_law31_exponents_as_fractions_fill_num_and_den():
    model = load_model("arm3")
    g = gain_vector(model, "law31", dict(LAW31, gamma="5/3", eta=Fraction(3, 5)))
    names = model.manifest["gains"]["law31"]
    assert g[names.index("gamma_num")] == 5 and g[names.index("gamma_den")] == 3
    assert g[names.index("eta_num")] == 3 and g[names.index("eta_den")] == 5


@pytest.mark.parametrize("gamma, eta, match", [("3/2", "3/5", "even denominator"),
                                               ("5/3", "1/2", "even denominator"),
                                               ("7/3", "3/5", r"\(1, 2\]"),
                                               ("5/3", "7/5", r"\(0, 1\]")])
def test_law31_refuses_exponents_without_a_real_power(gamma, eta, match):
    with pytest.raises(GainError, match=match):
        gain_vector(load_model("arm3"), "law31", dict(LAW31, gamma=gamma, eta=eta))


def test_missing_unknown_and_non_finite_gains_are_named():
    model = load_model("arm3")
    with pytest.raises(GainError, match=r"missing \['k3'\]"):
        gain_vector(model, "step_free", dict(k4=0.1, gamma_pp=9 / 7, phi=2.0))
    with pytest.raises(GainError, match=r"non-finite \['k4'\]"):
        gain_vector(model, "step_free", dict(k3=5.0, k4=np.nan, gamma_pp=9 / 7, phi=2.0))
