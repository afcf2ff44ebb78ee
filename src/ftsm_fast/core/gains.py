"""Gain vectors for the step kernels, by name, validated against the controller registry.

The registry (``codegen/controllers.py``, exported into ``manifest.json["controllers"]``) gives
each controller's gains in vector order with their defaults (the paper's Section IV values where
it states them), units and the ranges its proof needs: ε0, ε1, k1, k2, φ > 0; 0 < α1 < ε1
(α1 = ε1 − h, h > 0); 1 < γ', γ'' ≤ 2; 0 < η' ≤ 1; δ̇ mode 0 or 1. Law 31 takes its exponents γ
and η as fractions with odd denominators: only then is the real power of a negative s or ṡ defined
(Remark 1), so other exponents are refused here rather than turned into NaN.
"""

from __future__ import annotations

import json
import numbers
import re
from fractions import Fraction

import numpy as np

from ftsm_fast.core.manifest import BuiltModel
from ftsm_fast.core.registry import Gain
from ftsm_fast.core.validation import number, shown


class GainError(ValueError):
    """A gain is unknown, not a number, or outside the range the law's proof needs."""


def defaults(model: BuiltModel, controller: str) -> dict[str, float]:
    """The registry's default gains of ``controller`` by name (law 31's exponents as fractions)."""
    return model.controllers[controller].defaults


#: Law 31's exponents p/q: denominators up to this (a float must be such a fraction exactly).
MAX_DENOMINATOR = 1000


def _real(controller: str, name: str, value) -> float:
    if isinstance(value, np.bool_):  # (numbers.Real does not hold NumPy's bool; bool it does)
        value = bool(value)
    return number(f"gains of {controller}: '{name}'", value, error=GainError)


def _fraction(controller: str, name: str, value) -> Fraction:
    """An exponent as a fraction p/q (q ≤ MAX_DENOMINATOR): a Fraction, an int, a "p/q" string,
    or a float that is such a fraction to rounding (5/3 as 1.6666666666666667, not 1.6667)."""
    if not isinstance(value, str | Fraction | numbers.Integral) or isinstance(value, bool):
        x = _real(controller, name, value)
        frac = Fraction(x).limit_denominator(MAX_DENOMINATOR)
        if float(frac) != x:
            raise GainError(f"gains of {controller}: '{name}' = {x!r} is not a fraction p/q with q"
                            f" <= {MAX_DENOMINATOR}; give it as a fraction, e.g. '5/3'")
        return frac
    try:
        if isinstance(value, str) and len(value) > 40:
            raise ValueError
        frac = Fraction(value.strip() if isinstance(value, str) else value)
    except (ValueError, ZeroDivisionError):
        raise GainError(f"gains of {controller}: '{name}' must be a fraction p/q, got"
                        f" {shown(value)}") from None
    if frac.denominator > MAX_DENOMINATOR or abs(frac.numerator) > 2 * MAX_DENOMINATOR:
        raise GainError(f"gains of {controller}: '{name}' = {shown(value)} needs a denominator"
                        f" <= {MAX_DENOMINATOR}")
    return frac


def _bound(b: float | str | None, named: dict[str, float]) -> float | None:
    return named.get(b) if isinstance(b, str) else b


def _check_range(controller: str, g: Gain, x, named: dict[str, float]) -> None:
    low, high = _bound(g.low, named), _bound(g.high, named)
    too_low = low is not None and (x <= low if g.low_open else x < low)
    too_high = high is not None and (x >= high if g.high_open else x > high)
    if too_low or too_high:
        lo = "−∞" if g.low is None else (f"{g.low} = {low:g}" if isinstance(g.low, str)
                                         else f"{low:g}")
        hi = "∞" if g.high is None else (f"{g.high} = {high:g}"
                                         if isinstance(g.high, str) else f"{high:g}")
        interval = f"{'(' if g.low_open else '['}{lo}, {hi}{')' if g.high_open else ']'}"
        raise GainError(f"gains of {controller}: '{g.name}' = {x} must lie in {interval}"
                        f" ({g.doc})")


def gain_vector(model: BuiltModel, controller: str, values: dict | None = None) -> np.ndarray:
    """The gain vector of ``controller``: the registry's defaults, overridden by ``values``.

    Parameters
    ----------
    model : BuiltModel
    controller : str
        A controller of the model (``"step"``, ``"law31"``, ``"step_free"``, …).
    values : dict, optional
        Gain name → value. Law 31's exponents are given as ``gamma``/``eta`` (a Fraction, a
        ``"p/q"`` string, an int or a float) or as their ``*_num``/``*_den`` slots.

    Returns
    -------
    ndarray, shape (G,)
        In the order of ``model.controllers[controller].gain_vector``.

    Raises
    ------
    UnknownController
        ``controller`` is not a controller of the model.
    GainError
        For an unknown gain, a value that is not a real number, or one outside its range.
    """
    entry = model.trackers[controller] if controller in model.trackers else \
        model.controllers[controller]
    gains = entry.gains
    if values is not None and not isinstance(values, dict):
        raise GainError(f"gains of {controller}: values must be a dict of gain name → value, got"
                        f" {type(values).__name__}")
    given = dict(values or {})
    slots = set(entry.gain_vector)
    unknown = [k for k in given if k not in slots and k not in {g.name for g in gains}]
    if unknown:
        raise GainError(f"gains of {controller}: unknown {unknown}; expected"
                        f" {list(entry.gain_vector)}"
                        " (law 31 also takes gamma and eta as fractions)")
    named: dict[str, float] = {}
    vector: dict[str, float] = {}
    for g in gains:
        name = g.name
        if g.kind == "odd_rational":
            slots_given = f"{name}_num" in given or f"{name}_den" in given
            if slots_given and name in given:
                raise GainError(f"gains of {controller}: give '{name}' or"
                                f" '{name}_num'/'{name}_den', not both")
            if slots_given:
                num = _real(controller, f"{name}_num", given.get(f"{name}_num"))
                den = _real(controller, f"{name}_den", given.get(f"{name}_den"))
                if num != int(num) or den != int(den) or not 0 < den <= MAX_DENOMINATOR:
                    raise GainError(f"gains of {controller}: '{name}' = {num}/{den} needs integer"
                                    f" numerator and integer denominator in 1..{MAX_DENOMINATOR}")
                frac = Fraction(int(num), int(den))
            else:
                frac = _fraction(controller, name, given.get(name, g.default))
            if frac.denominator % 2 == 0:
                raise GainError(f"gains of {controller}: '{name}' = {frac} has an even denominator;"
                                " the real power of a negative base is undefined (Remark 1): use"
                                " an odd denominator")
            _check_range(controller, g, frac, named)
            named[name] = float(frac)
            vector[f"{name}_num"], vector[f"{name}_den"] = frac.numerator, frac.denominator
            continue
        x = _real(controller, name, given.get(name, g.default))
        if g.kind == "choice" and x not in g.choices:
            raise GainError(f"gains of {controller}: '{name}' = {x} must be one of"
                            f" {[int(c) if c == int(c) else c for c in g.choices]}"
                            f" ({g.doc})")
        named[name] = vector[name] = x
    for g in gains:  # ranges last: a bound may name a gain given later (α1 < ε1)
        if g.kind == "real":
            _check_range(controller, g, named[g.name], named)
    return np.array([float(vector[k]) for k in entry.gain_vector])


def named_gains(model: BuiltModel, controller: str, values: dict | None = None) -> dict[str, float]:
    """Every gain of ``controller`` by name: the defaults overridden by ``values`` (validated)."""
    vector = gain_vector(model, controller, values)
    entry = model.controllers[controller]
    slots = dict(zip(entry.gain_vector, vector.tolist(), strict=True))
    out = {}
    for g in entry.gains:
        name = g.name
        out[name] = (slots[f"{name}_num"] / slots[f"{name}_den"] if g.kind == "odd_rational"
                     else slots[name])
    return out


def gain_table(model: BuiltModel, controller: str) -> str:
    """Markdown table of ``controller``'s gains from the registry: name, symbol, default, unit,
    admissible range and source (the tables of docs/kernels.md are this function's output)."""
    lines = ["| gain | symbol | default | unit | range | meaning and source |",
             "|---|---|---|---|---|---|"]
    for g in model.controllers[controller].gains:
        if g.kind == "choice":
            rng = " or ".join(f"{c:g}" for c in g.choices)
        else:
            lo = "−∞" if g.low is None else g.low
            hi = "∞" if g.high is None else g.high
            rng = (f"{'(' if g.low_open else '['}{lo:g}" if not isinstance(lo, str)
                   else f"({lo}") + f", {hi if isinstance(hi, str) else format(hi, 'g')}" + (
                ")" if g.high_open else "]")
            if g.kind == "odd_rational":
                rng += ", odd denominator"
        doc = g.doc.replace("|", "\\|")  # |s| inside a Markdown table cell
        lines.append(f"| `{g.name}` | {g.symbol} | {g.default:.6g} | {g.unit} |"
                     f" {rng} | {doc} |")
    return "\n".join(lines)


def read_gains_file(path) -> dict[str, dict[str, float]]:
    """The gain tables of a gains file (TOML; ``python -m ftsm_fast tune`` writes one as
    ``best.toml``): ``[gains.<controller>]`` tables of gain name → number, as in a campaign
    spec. Values are checked against a model by :func:`gain_vector` when they are used; here
    only the file's shape, every error naming the file and the table."""
    from ftsm_fast.core.validation import load_toml

    data = load_toml(path, "a gains file", GainError)
    tables = data.get("gains")
    extra = sorted(set(data) - {"gains", "tuned"})
    if extra or not isinstance(tables, dict) or not tables or \
            not all(isinstance(t, dict) for t in tables.values()):
        found = ", ".join(extra) if extra else "no [gains.<controller>] table"
        raise GainError(f"{path}: a gains file holds [gains.<controller>] tables of gain name ="
                        f" number, and nothing else (found {found})")
    for ctrl, table in tables.items():
        for name, value in table.items():
            fraction = isinstance(value, str) and re.fullmatch(r"\s*-?\d+\s*/\s*\d+\s*", value)
            if isinstance(value, bool) or not (isinstance(value, int | float) or fraction):
                raise GainError(f"{path}: table [gains.{ctrl}]: '{name}' must be a number (law"
                                f" 31's exponents also a \"p/q\" string), got {shown(value)}")
    return {c: dict(t) for c, t in tables.items()}


#: What a tune's gains file records of the runs the gains were tuned on (its ``[tuned]`` table).
TUNED_FIELDS = ("model", "scenario", "plant", "rate", "duration", "substeps")


def read_tuned(path) -> dict:
    """The ``[tuned]`` table of a gains file: the settings its gains were tuned at (a subset
    of :data:`TUNED_FIELDS`; empty for a file written by hand or by an older tune)."""
    from ftsm_fast.core.validation import load_toml

    tuned = load_toml(path, "a gains file", GainError).get("tuned", {})
    if not isinstance(tuned, dict) or set(tuned) - set(TUNED_FIELDS):
        raise GainError(f"{path}: table [tuned] holds {', '.join(TUNED_FIELDS)} (the settings"
                        f" the gains were tuned at), got {shown(tuned)}")
    return dict(tuned)


def gains_for(path, controller: str | None) -> tuple[str, dict[str, float]]:
    """(controller, gains) of a gains file: the table of ``controller``, or with None the
    file's only table."""
    tables = read_gains_file(path)
    if controller is None:
        if len(tables) != 1:
            raise GainError(f"{path}: holds gains of {', '.join(tables)}; name the controller"
                            " (--controller)")
        return next(iter(tables.items()))
    if controller not in tables:
        raise GainError(f"{path}: has no table [gains.{controller}] (it holds"
                        f" {', '.join(tables)})")
    return controller, tables[controller]


def gains_toml(tables: dict[str, dict[str, float]], comment: str = "",
               tuned: dict | None = None) -> str:
    """A gains file's text: ``[gains.<controller>]`` tables, every value exactly (repr), so
    that reading it back gives the same floats; ``tuned``: the ``[tuned]`` table of the
    settings the gains were tuned at (:func:`read_tuned`)."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    if tuned:
        lines += ["", "[tuned]"]
        lines += [f"{k} = {json.dumps(v) if isinstance(v, str) else repr(v)}"
                  for k, v in tuned.items() if v is not None]
    for ctrl, table in tables.items():
        lines += ["", f"[gains.{ctrl}]"]
        lines += [f"{name} = {float(value)!r}" for name, value in table.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
