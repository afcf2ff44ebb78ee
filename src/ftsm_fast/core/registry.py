"""The controller registry of a built model, typed: ``Model.controllers[name]`` is a
:class:`ControllerEntry`.

The generator's registry (``codegen/controllers.py``) is exported into
``manifest.json["controllers"]``; this is the one reader of it. Every consumer (simulation,
campaigns, tuning, the FMU, the MuJoCo plugin and loop, Drake, deployment) takes an entry's
gains, tracked joints, state and diagnostics layouts and assumptions from here, and an unknown
name is one error, :class:`UnknownController`, worded once.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ftsm_fast.core.validation import SpecError

#: What a controller assumes of the plant (``ControllerEntry.assumes``): the paper's arm with its
#: passive joints free of actuation ("paper"), their brakes engaged ("locked"), no brake at all
#: ("free", law 58), or every joint actuated ("full").
ASSUMPTIONS = ("paper", "locked", "free", "full", "trajectory")


class UnknownController(SpecError, KeyError):
    """A model has no controller of that name (a :class:`SpecError`, and a ``KeyError`` as a
    mapping's lookup is)."""

    __str__ = SpecError.__str__  # the message as written, not KeyError's quoted repr


@dataclass(frozen=True)
class Gain:
    """One gain of a controller: its name, symbol, unit and meaning, the registry's default,
    and its admissible range (``low``/``high`` a number, None for none, or another gain's name
    that bounds it; ``kind`` "real", "odd_rational" (an exponent p/q, q odd) or "choice"
    (one of ``choices``))."""

    name: str
    symbol: str
    unit: str
    doc: str
    default: float
    kind: str
    low: float | str | None
    high: float | str | None
    low_open: bool
    high_open: bool
    choices: tuple[float, ...] | None = None

    def range_check(self, index: dict[str, int]) -> dict:
        """The range check of this gain as the C wrappers (the FMU, the MuJoCo plugin) test
        it: ``check`` ("range" or "integer"), ``low``, ``high`` (± inf where open-ended),
        ``high_ref`` (``index[name]`` of the gain that bounds it above, −1: ``high``),
        ``low_open``, ``high_open``."""
        if self.kind == "choice":
            choices = sorted(self.choices)
            if choices != list(range(int(choices[0]), int(choices[-1]) + 1)):
                raise ValueError(f"gain {self.name}: the C wrappers check only consecutive"
                                 " integer choices")
            return dict(check="integer", low=choices[0], high=choices[-1], low_open=False,
                        high_open=False)
        high = self.high
        return dict(check="range", low=-math.inf if self.low is None else self.low,
                    high=math.inf if high is None or isinstance(high, str) else high,
                    high_ref=index[high] if isinstance(high, str) else -1,
                    low_open=self.low_open, high_open=self.high_open)

    @classmethod
    def of(cls, g: dict) -> Gain:
        return cls(name=g["name"], symbol=g["symbol"], unit=g["unit"], doc=g["doc"],
                   default=g["default"], kind=g["kind"], low=g["low"], high=g["high"],
                   low_open=g["low_open"], high_open=g["high_open"],
                   choices=tuple(g["choices"]) if g.get("choices") is not None else None)


@dataclass(frozen=True)
class ControllerEntry:
    """One step kernel of a built model, as the registry describes it.

    Attributes
    ----------
    name : str
        The step kernel's name, the registry's key (``"step"``: observer + law 44).
    law : str
        The law it computes: ``"44"``, ``"31"``, ``"58"``, ``"smc"``, ``"ctc"``.
    switching : str
        Its switching function (``"sign"``, ``"sat"``, ``"tanh"``, ``"implicit"``).
    assumes : str
        What it assumes of the plant, one of :data:`ASSUMPTIONS`.
    doc : str
        One line on what it is.
    gains : tuple of Gain
        Its gains in the registry's order.
    gain_vector : tuple of str
        The slots of the packed gain vector the kernel reads (law 31's exponents are one
        name each here; :func:`ftsm_fast.core.manifest.gain_slots` splits them for C).
    state, diag : tuple of (str, int)
        The controller state's and the diagnostics' blocks, in order, with their sizes.
    state_meaning, diag_meaning : dict
        Each block's meaning and unit.
    per_joint : tuple of str
        The blocks with one entry per tracked joint.
    reference_size : int
        R, the size of the reference q_d (and of every per-joint block).
    tracked : tuple of int
        The 0-based joints the reference drives: every joint when R = m, else the actuated ones.
    """

    name: str
    law: str
    switching: str
    assumes: str
    doc: str
    gains: tuple[Gain, ...]
    gain_vector: tuple[str, ...]
    state: tuple[tuple[str, int], ...]
    diag: tuple[tuple[str, int], ...]
    per_joint: tuple[str, ...]
    reference_size: int
    tracked: tuple[int, ...]
    state_meaning: dict = field(compare=False, repr=False)
    diag_meaning: dict = field(compare=False, repr=False)

    @classmethod
    def of(cls, name: str, entry: dict, m: int, active: tuple[int, ...]) -> ControllerEntry:
        """The entry ``name`` of a manifest's registry, for a model of ``m`` joints."""
        R = int(entry["reference_size"])
        return cls(name=name, law=str(entry["law"]), switching=entry["switching"],
                   assumes=entry["assumes"], doc=entry["doc"],
                   gains=tuple(Gain.of(g) for g in entry["gains"]),
                   gain_vector=tuple(entry["gain_vector"]),
                   state=tuple((b, int(s)) for b, s in entry["state"]),
                   diag=tuple((b, int(s)) for b, s in entry["diag"]),
                   per_joint=tuple(entry["per_joint"]), reference_size=R,
                   tracked=tuple(range(m)) if R == m else tuple(active),
                   state_meaning=dict(entry["state_meaning"]),
                   diag_meaning=dict(entry["diag_meaning"]))

    @property
    def state_size(self) -> int:
        """The length of the controller state vector."""
        return sum(size for _, size in self.state)

    @property
    def diag_size(self) -> int:
        """The length of the diagnostics vector."""
        return sum(size for _, size in self.diag)

    @property
    def defaults(self) -> dict[str, float]:
        """The registry's default gains by name."""
        return {g.name: g.default for g in self.gains}

    @property
    def free(self) -> bool:
        """Whether it is a law for an arm without a brake (its passive joints swing)."""
        return self.assumes == "free"

    def initial_state(self, qd0: np.ndarray, delta0: float | np.ndarray = 1.0,
                      h1_0: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """The controller state at t = 0, shape (S,) (``out`` if given): z(0) = q̇(0) + δ(0)
        of the tracked joints (eq. 16; ``qd0`` (m,), ``delta0`` a number or (R,)), law 58's
        ĥ1(0) = ``h1_0``, every other block (δ of the previous sample) 0."""
        out = np.zeros(self.state_size) if out is None else out
        offset = 0
        for block, size in self.state:
            part = out[offset:offset + size]
            if block == "z":
                part[:] = np.asarray(qd0, dtype=float)[list(self.tracked)] + delta0
            else:
                part[:] = h1_0 if block == "h1_hat" else 0.0
            offset += size
        return out

    def initial_error(self, q0: np.ndarray, q_ref0: np.ndarray) -> np.ndarray:
        """e(0) = q(0) − q_d(0) of the tracked joints (eq. 29), shape (R,), from ``q0`` (m,)
        and ``q_ref0`` (R,)."""
        return np.asarray(q0, dtype=float)[list(self.tracked)] - q_ref0

    def gain_slots(self) -> list[dict]:
        """The gain vector as the kernel reads it, slot by slot in :attr:`gain_vector` order:
        ``name``, ``default`` and the range check of :meth:`Gain.range_check` (``high_ref`` an
        index into these slots). Every C wrapper lays out its gains by this, so none can
        disagree with the kernel's vector (law 31's exponents are two slots each, an integer
        numerator and denominator; their ratio's range and the odd denominator are the
        kernel's own checks, fault 5)."""
        index = {name: k for k, name in enumerate(self.gain_vector)}
        out = []
        for g in self.gains:
            if g.kind == "odd_rational":
                frac = Fraction(g.default).limit_denominator(1000)
                for part, value, low in (("num", frac.numerator, -math.inf),
                                         ("den", frac.denominator, 1.0)):
                    out.append(dict(name=f"{g.name}_{part}", default=float(value),
                                    check="integer", low=low, high=math.inf, high_ref=-1,
                                    low_open=False, high_open=False))
                continue
            out.append(dict(name=g.name, default=float(g.default), **g.range_check(index)))
        if [s["name"] for s in out] != list(self.gain_vector):
            raise ValueError(f"gain slots {[s['name'] for s in out]} are not the kernel's"
                             f" vector {list(self.gain_vector)}")
        return out

    def gain(self, name: str) -> Gain:
        """The gain ``name`` (a ``KeyError`` naming the gains when it has none)."""
        for g in self.gains:
            if g.name == name:
                return g
        raise KeyError(f"controller {self.name!r} has no gain {name!r} (gains:"
                       f" {', '.join(g.name for g in self.gains)})")


class Controllers(Mapping[str, ControllerEntry]):
    """The registry of one model: name → :class:`ControllerEntry`, in the build's order."""

    def __init__(self, model_name: str, manifest: dict, section: str = "controllers") -> None:
        m, active = int(manifest["m"]), tuple(manifest["active"])
        self.model_name = model_name
        self._entries = {name: ControllerEntry.of(name, entry, m, active)
                         for name, entry in manifest.get(section, {}).items()}

    def __getitem__(self, name: str) -> ControllerEntry:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise UnknownController(self.unknown(name)) from None

    def unknown(self, name: object) -> str:
        """The one wording of an unknown controller."""
        return (f"model {self.model_name!r} has no controller {name!r} (controllers:"
                f" {', '.join(self._entries)})")

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"<Controllers of {self.model_name!r}: {', '.join(self._entries)}>"
