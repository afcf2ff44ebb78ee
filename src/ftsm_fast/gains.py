"""Gain vectors for the step kernels, by name, validated.

The order of each kernel's gain vector is in ``manifest.json["gains"]``. Law 31 takes its
exponents γ and η as fractions with odd denominators: only then is the real power of a negative
s or ṡ defined (Remark 1), so other exponents are refused here rather than turned into NaN.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ftsm_fast.loader import Model


class GainError(ValueError):
    """A gain is missing, unknown or outside the range the law's proof needs."""


def _odd_rational(name: str, value, low: Fraction, high: Fraction,
                  low_open: bool) -> Fraction:
    frac = Fraction(value).limit_denominator(1000) if isinstance(value, float) else Fraction(value)
    if frac.denominator % 2 == 0:
        raise GainError(f"gains: '{name}' = {frac} has an even denominator; the real power of a"
                        " negative base is undefined (Remark 1): use an odd denominator")
    if not ((low < frac if low_open else low <= frac) and frac <= high):
        raise GainError(f"gains: '{name}' = {frac} must lie in {'(' if low_open else '['}"
                        f"{low}, {high}]")
    return frac


def gain_vector(model: Model, kernel: str, values: dict) -> np.ndarray:
    """The gain vector of ``kernel`` from named values; law 31 accepts ``gamma`` and ``eta`` as
    fractions (``Fraction(5, 3)``, ``"5/3"``) in place of the num/den pairs."""
    names = model.manifest["gains"].get(kernel)
    if names is None:
        raise GainError(f"gains: model {model.name!r} has no kernel {kernel!r}")
    values = dict(values)
    if kernel == "law31":
        for key, low, high, low_open in (("gamma", Fraction(1), Fraction(2), True),
                                         ("eta", Fraction(0), Fraction(1), True)):
            if key in values:
                frac = _odd_rational(key, values.pop(key), low, high, low_open)
                values[f"{key}_num"], values[f"{key}_den"] = frac.numerator, frac.denominator
        for key in ("gamma", "eta"):
            if f"{key}_num" in values:
                _odd_rational(key, Fraction(int(values[f"{key}_num"]), int(values[f"{key}_den"])),
                              Fraction(1 if key == "gamma" else 0), Fraction(2 if key == "gamma"
                                                                             else 1), True)
    missing = [n for n in names if n not in values]
    unknown = [k for k in values if k not in names]
    if missing or unknown:
        raise GainError(f"gains of {kernel}: missing {missing}, unknown {unknown}; "
                        f"expected {list(names)}")
    out = np.array([float(values[n]) for n in names])
    bad = [n for n, v in zip(names, out, strict=True) if not math.isfinite(v)]
    if bad:
        raise GainError(f"gains of {kernel}: non-finite {bad}")
    return out
