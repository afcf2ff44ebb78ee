"""A tune's search space: which gains of the controller are searched, over which ranges and on
which scale. Every point of the space is an admissible gain set *by construction*: a gain whose
bound is another gain (α1 < ε1, eq. 44) is searched as a fraction of the way to that bound, and
the space is refused unless every corner of its box passes the registry's checks
(:func:`ftsm_fast.core.gains.gain_vector`; the bounds are linear, so the corners bound the box)."""

from __future__ import annotations

import dataclasses
import itertools

from ftsm_fast.core.gains import GainError, gain_vector
from ftsm_fast.core.registry import Gain
from ftsm_fast.core.validation import SpecError, number, shown

#: A gain with one end of its range infinite is searched from its default / SPAN to × SPAN.
SPAN = 10.0
#: An open end of a finite range moves in by this fraction of the range's width.
OPEN_MARGIN = 0.01
#: A gain bounded by another is searched over this fraction of the way to its bound.
FRACTION = (0.05, 0.95)
#: A range whose ends differ by this factor or more is searched on a log scale by default.
LOG_SPAN = 10.0
#: The most gains a tune searches (the corner check visits 2^d corners).
MAX_DIMENSIONS = 12


class TuneError(SpecError):
    """A tune spec or folder that cannot be run (the message names the file and the field)."""


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One searched gain. A real gain is searched over [low, high] (log scale if ``log``); one
    with ``bound`` set is searched as a fraction f ∈ [low, high] of the way from ``origin`` to
    the gain ``bound``: gain = origin + f (bound − origin). A choice gain takes one of
    ``choices``."""

    gain: str
    low: float = 0.0
    high: float = 0.0
    log: bool = False
    bound: str | None = None
    origin: float = 0.0
    choices: tuple[float, ...] = ()

    @property
    def param(self) -> str:
        """The name of Optuna's parameter (``alpha1_fraction`` for a fraction of its bound)."""
        return f"{self.gain}_fraction" if self.bound else self.gain

    def distribution(self):
        """Optuna's distribution of the parameter."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution

        if self.choices:
            return CategoricalDistribution(list(self.choices))
        return FloatDistribution(self.low, self.high, log=self.log)

    def suggest(self, trial) -> float:
        """Draw the parameter in an Optuna trial (as ``study.ask`` with :meth:`distribution`)."""
        if self.choices:
            return trial.suggest_categorical(self.param, list(self.choices))
        return trial.suggest_float(self.param, self.low, self.high, log=self.log)

    def ends(self) -> tuple:
        return self.choices or (self.low, self.high)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}


def gains_of(space: tuple[Dimension, ...], params: dict, fixed: dict[str, float]
             ) -> dict[str, float]:
    """Every gain of the controller for a point ``params`` (parameter name → value) of the
    space: the fixed gains, with the searched ones set (a bounded gain after its bound)."""
    gains = dict(fixed)
    for d in sorted(space, key=lambda d: d.bound is not None):
        x = float(params[d.param])
        gains[d.gain] = d.origin + x * (gains[d.bound] - d.origin) if d.bound else x
    return gains


def params_of(space: tuple[Dimension, ...], gains: dict[str, float]) -> dict | None:
    """The point of the space at ``gains`` (the inverse of :func:`gains_of`), or None when
    ``gains`` lie outside it (then the registry defaults are not enqueued as a trial)."""
    params = {}
    for d in space:
        x = gains[d.gain]
        if d.bound:
            x = (x - d.origin) / (gains[d.bound] - d.origin)
        if d.choices:
            if x not in d.choices:
                return None
        elif not d.low <= x <= d.high:
            return None
        params[d.param] = x
    return params


def _range(where: str, value) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise TuneError(f"{where} must be a range [low, high], got {shown(value)}")
    lo, hi = (number(f"{where} entry {k + 1}", v, error=TuneError) for k, v in enumerate(value))
    if not lo < hi:
        raise TuneError(f"{where} = {shown(value)}: low must be below high")
    return lo, hi


def default_range(g: Gain, default: float) -> tuple[float, float]:
    """A real gain's default search range: its registry range narrowed to finite bounds (open
    ends moved in by OPEN_MARGIN of the width), or default / SPAN … default × SPAN where an end
    is infinite, clipped to the registry's range."""
    lo_r, hi_r = g.low, g.high
    if lo_r is not None and hi_r is not None:
        margin = OPEN_MARGIN * (hi_r - lo_r)
        return (lo_r + margin if g.low_open else lo_r,
                hi_r - margin if g.high_open else hi_r)
    size = abs(default) if default else 1.0
    lo, hi = (default - size, default + size) if default <= 0 else (default / SPAN,
                                                                  default * SPAN)
    if lo_r is not None:
        lo = max(lo, lo_r + (OPEN_MARGIN * size if g.low_open else 0.0))
    if hi_r is not None:
        hi = min(hi, hi_r - (OPEN_MARGIN * size if g.high_open else 0.0))
    return lo, hi


def search_space(model, controller: str, table, fixed: dict[str, float], source: str
                 ) -> tuple[Dimension, ...]:
    """The search space of ``[tune] gains`` (``table``): a list of gain names (each over its
    default range) or a table of gain name → ``[low, high]``, or an inline table with
    ``range``, ``log`` (bool) or, for a gain bounded by another, ``fraction`` = [low, high] ⊂
    (0, 1). ``fixed`` holds every gain's value outside the space."""
    where = f"{source}: table [tune.gains]"
    if isinstance(table, list):
        if not all(isinstance(n, str) for n in table) or len(set(table)) != len(table):
            raise TuneError(f"{where} must list distinct gain names, got {shown(table)}")
        table = {n: {} for n in table}
    if not isinstance(table, dict) or not table:
        raise TuneError(f"{where} is required: the gains to search (a list of names, or a"
                        " table of name → [low, high])")
    registry = {g.name: g for g in model.controllers[controller].gains}
    unknown = [n for n in table if n not in registry]
    if unknown:
        raise TuneError(f"{where}: {controller} has no gain {', '.join(map(repr, unknown))} (its"
                        f" gains: {', '.join(registry)})")
    if len(table) > MAX_DIMENSIONS:
        raise TuneError(f"{where}: {len(table)} gains; a tune searches at most"
                        f" {MAX_DIMENSIONS}")
    space = []
    for name, spec in table.items():
        g, at = registry[name], f"{where}: '{name}'"
        if isinstance(spec, list):
            spec = {"range": spec}
        if not isinstance(spec, dict):
            raise TuneError(f"{at} must be [low, high] or a table (range, log, fraction), got"
                            f" {shown(spec)}")
        allowed = ("fraction",) if isinstance(g.high, str) and g.high in table else \
            ("range", "log")
        extra = sorted(set(spec) - set(allowed))
        if extra:
            hint = (f"; its bound {g.high} is searched too, so it is searched as a fraction"
                    f" of the way to it: {name} = {{ fraction = [0.05, 0.95] }}"
                    if allowed == ("fraction",) else "")
            raise TuneError(f"{at}: unknown key {', '.join(extra)} (allowed:"
                            f" {', '.join(allowed)}){hint}")
        if g.kind == "odd_rational":
            raise TuneError(f"{at}: law 31's exponents are fractions with odd denominators and"
                            " are not searched; tune law 44 (gamma_p, eta_p) instead")
        if g.kind == "choice":
            if spec:
                raise TuneError(f"{at} takes one of {list(g.choices)}: list it with no range")
            space.append(Dimension(name, choices=tuple(float(c) for c in g.choices)))
            continue
        if isinstance(g.low, str):
            raise TuneError(f"{at}: a gain bounded below by another gain is not searched")
        if allowed == ("fraction",):
            lo, hi = _range(f"{at}: fraction", spec.get("fraction", list(FRACTION)))
            if not 0 < lo < hi < 1:
                raise TuneError(f"{at}: fraction = [{lo:g}, {hi:g}] must lie inside (0, 1)")
            space.append(Dimension(name, lo, hi, bound=g.high, origin=g.low or 0.0))
            continue
        if "range" in spec:
            lo, hi = _range(f"{at}: range", spec["range"])
        else:
            resolved = dataclasses.replace(g, high=fixed[g.high]) if isinstance(g.high, str) else g
            lo, hi = default_range(resolved, fixed[name])
            # a fixed gain bounded by this one (α1 < ε1): the range starts above it
            for h in registry.values():
                if h.high == name and h.name not in table:
                    lo = max(lo, fixed[h.name] * (1 + OPEN_MARGIN))
            if not lo < hi:
                raise TuneError(f"{at}: no default range (give one: {name} = [low, high])")
        log = spec.get("log", lo > 0 and hi / lo >= LOG_SPAN)
        if not isinstance(log, bool) or (log and lo <= 0):
            raise TuneError(f"{at}: log must be true or false (true only for a range above 0),"
                            f" got {shown(log)}")
        space.append(Dimension(name, lo, hi, log=log))
    space = tuple(space)
    _check_corners(model, controller, space, fixed, where)
    return space


def _check_corners(model, controller: str, space: tuple[Dimension, ...], fixed: dict,
                   where: str) -> None:
    """Every corner of the box passes the registry's checks, or the spec is refused naming the
    corner: then no point inside it can fail them (each bound is linear in the gains)."""
    for corner in itertools.product(*(d.ends() for d in space)):
        params = {d.param: x for d, x in zip(space, corner, strict=True)}
        try:
            gain_vector(model, controller, gains_of(space, params, fixed))
        except GainError as exc:
            shown_corner = ", ".join(f"{k} = {v:g}" for k, v in params.items())
            raise TuneError(f"{where}: the corner ({shown_corner}) of the ranges is not an"
                            f" admissible gain set: {exc}") from None
