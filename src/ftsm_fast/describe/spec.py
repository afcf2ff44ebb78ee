"""Robot description: a TOML file → a validated :class:`ArmSpec`.

Every error names the file, the field and the offending value, so a bad description never
surfaces as a traceback from inside SymPy.
"""

from __future__ import annotations

import keyword
import re
from dataclasses import dataclass

from ftsm_fast.core.parameters import GLOBAL_FIELDS, LINK_FIELDS, LINK_KINDS
from ftsm_fast.core.validation import SpecError, check_table, field_number

#: Optional top-level lists of 1-based joint numbers.
JOINT_LISTS = ("passive", "brake")
#: Optional per-link fields: the joint's friction (manifest "joints"; not parameters).
FRICTION_FIELDS = ("damping", "friction")
#: The largest arm the generator builds in minutes (m = 10: about 2.5 min on 2 cores;
#: docs/own_robot.md).
MAX_LINKS = 10
#: A model name becomes a Python package, C identifiers (<name>_step, <NAME>_MODEL_H) and CasADi
#: function names: lower-case ASCII letters and digits, single underscores between them.
NAME_PATTERN = re.compile(r"[a-z][a-z0-9]*(_[a-z0-9]+)*")
NAME_MAX = 40
#: Names CasADi's code generator refuses for a whole file.
RESERVED_NAMES = ("null", "jac", "hess")


@dataclass(frozen=True)
class LinkSpec:
    """One link of the planar arm with the motor that drives its joint (Siciliano §7.2).

    ``a`` is the link length, ``l`` the distance of its centre of mass from joint i, ``m_l`` and
    ``I_l`` its mass and centroidal inertia; ``m_m``, ``I_m``, ``k_r`` are mass, rotor inertia and
    gear ratio of motor i, which sits on joint i's axis and is carried by link i-1.
    """

    a: float
    l: float  # noqa: E741 - the paper's name
    m_l: float
    I_l: float
    m_m: float
    I_m: float
    k_r: float
    passive: bool = False
    brake: bool = False
    damping: float = 0.0  # viscous friction of joint i, N m s/rad (optional field)
    friction: float = 0.0  # Coulomb friction of joint i, N m (optional field)


@dataclass(frozen=True)
class ArmSpec:
    """A validated planar m-link arm description."""

    name: str
    source: str
    links: tuple[LinkSpec, ...]
    g0: float
    f_s: float
    f_d: float

    #: The description family (:class:`~ftsm_fast.describe.robot.RobotSpec`).
    family = "planar"

    @property
    def m(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``joint1`` … ``joint<m>`` (a planar file names no joints)."""
        return tuple(f"joint{i + 1}" for i in range(self.m))

    @property
    def active(self) -> tuple[int, ...]:
        """0-based indices of the actuated joints (the paper's first n joints)."""
        return tuple(i for i, link in enumerate(self.links) if not link.passive)

    @property
    def passive(self) -> tuple[int, ...]:
        """0-based indices of the passive joints (the paper's last r joints)."""
        return tuple(i for i, link in enumerate(self.links) if link.passive)

    @property
    def param_names(self) -> tuple[str, ...]:
        """Flattened parameter names ``a1, l1, m_l1, ..., k_r<m>, g0, f_s, f_d``."""
        return param_names(self.m)

    @property
    def param_values(self) -> tuple[float, ...]:
        """Parameter values in the order of :attr:`param_names`."""
        values = [getattr(link, f) for link in self.links for f in LINK_FIELDS]
        return tuple(values + [self.g0, self.f_s, self.f_d])

    @property
    def param_kinds(self) -> tuple[str, ...]:
        """Per parameter, one of :data:`ftsm_fast.core.validation.PARAM_KINDS`
        (:data:`LINK_KINDS` per link field, global fields >= 0)."""
        return param_kinds(self.m)

    @property
    def brakes(self) -> tuple[bool, ...]:
        """Per joint: does it have a holding brake?"""
        return tuple(link.brake for link in self.links)

    @property
    def inputs(self) -> tuple[str, ...]:
        """The files the description was read from (hashed into the build manifest)."""
        return (self.source,)


def param_kinds(m: int) -> tuple[str, ...]:
    """The kinds of :func:`param_names` (m links)."""
    return tuple(LINK_KINDS[f] for _ in range(m) for f in LINK_FIELDS) + \
        ("nonnegative",) * len(GLOBAL_FIELDS)


def param_names(m: int) -> tuple[str, ...]:
    """Flattened parameter names of an m-link arm."""
    per_link = [f"{f}{i}" for i in range(1, m + 1) for f in LINK_FIELDS]
    return tuple(per_link + list(GLOBAL_FIELDS))


def check_model_name(name: object, source: str) -> str:
    """A model name usable as package, C and CasADi identifier, or a SpecError saying why not."""
    if not isinstance(name, str):
        raise SpecError(f"{source}: field 'name' must be a string, got {name!r}")
    shown = name if len(name) <= 60 else name[:57] + "..."
    if len(name) > NAME_MAX:
        raise SpecError(f"{source}: field 'name' = {shown!r} is {len(name)} characters; at most"
                        f" {NAME_MAX}")
    if not NAME_PATTERN.fullmatch(name):
        raise SpecError(f"{source}: field 'name' = {shown!r} must be a lower-case ASCII letter,"
                        " then lower-case letters, digits and single underscores between them"
                        " (it names a Python package and C symbols)")
    if keyword.iskeyword(name) or keyword.issoftkeyword(name) or name in RESERVED_NAMES:
        raise SpecError(f"{source}: field 'name' = {name!r} is reserved (a Python keyword or"
                        f" one of {', '.join(RESERVED_NAMES)}, which CasADi refuses)")
    return name


def _joint_list(source: str, field: str, value: object, m: int) -> tuple[int, ...]:
    """A list of distinct 1-based joint numbers in 1..m → sorted 0-based indices."""
    if not isinstance(value, list):
        raise SpecError(f"{source}: field '{field}' must be a list of joint numbers, got {value!r}")
    for j in value:
        if isinstance(j, bool) or not isinstance(j, int):
            raise SpecError(f"{source}: field '{field}' must hold joint numbers, got {j!r}")
        if not 1 <= j <= m:
            raise SpecError(f"{source}: field '{field}': joint {j} is out of range 1..{m}")
    if len(set(value)) != len(value):
        raise SpecError(f"{source}: field '{field}' repeats a joint: {value!r}")
    return tuple(sorted(j - 1 for j in value))


def spec_from_dict(data: dict, source: str) -> ArmSpec:
    """Validate a parsed description; ``source`` names the file in error messages."""
    known = {"name", "link", *GLOBAL_FIELDS, *JOINT_LISTS}
    for key in data:
        if key not in known:
            raise SpecError(f"{source}: unknown field '{key}' (known: {', '.join(sorted(known))})")
    for key in ("name", "link", *GLOBAL_FIELDS):
        if key not in data:
            raise SpecError(f"{source}: missing field '{key}'")
    name = data["name"]
    check_model_name(name, source)
    raw_links = data["link"]
    if not isinstance(raw_links, list) or len(raw_links) < 1:
        raise SpecError(f"{source}: field 'link' must list at least one [[link]], "
                        f"got {raw_links!r}")
    if len(raw_links) > MAX_LINKS:
        raise SpecError(
            f"{source}: field 'link' has {len(raw_links)} links; at most {MAX_LINKS} are supported"
        )
    links = []
    for i, raw in enumerate(raw_links, start=1):
        where = f"{source}: link {i}"
        check_table(where, raw, LINK_FIELDS + FRICTION_FIELDS)
        values = {}
        for field in LINK_FIELDS:
            if field not in raw:
                raise SpecError(f"{where}: missing field '{field}'")
            values[field] = field_number(where, field, raw[field], kind=LINK_KINDS[field])
        for field in FRICTION_FIELDS:
            values[field] = field_number(where, field, raw.get(field, 0.0), kind="nonnegative")
        links.append(values)
    passive = _joint_list(source, "passive", data.get("passive", []), len(links))
    brake = _joint_list(source, "brake", data.get("brake", []), len(links))
    for j in brake:
        if j not in passive:
            raise SpecError(f"{source}: field 'brake': joint {j + 1} is not passive")
    links = [LinkSpec(**v, passive=i in passive, brake=i in brake) for i, v in enumerate(links)]
    globals_ = {f: field_number(source, f, data[f], kind="nonnegative") for f in GLOBAL_FIELDS}
    spec = ArmSpec(name=name, source=source, links=tuple(links), **globals_)
    if not spec.active:
        raise SpecError(f"{source}: field 'passive': every joint is passive; one must be active")
    return spec


def uniform_spec(m: int, passive: tuple[int, ...] = (), name: str | None = None) -> ArmSpec:
    """An m-link arm with the paper's per-link values, for scaling studies and tests.

    ``passive`` holds 0-based joint indices; each passive joint gets a brake.
    """
    link = {"a": 1.0, "l": 0.5, "m_l": 10.0, "I_l": 1.0, "m_m": 1.0, "I_m": 1.0, "k_r": 1.0}
    data = {"name": name or f"arm{m}", "g0": 9.81, "f_s": 0.001, "f_d": 0.001,
            "link": [dict(link) for _ in range(m)], "passive": [i + 1 for i in passive],
            "brake": [i + 1 for i in passive]}
    return spec_from_dict(data, f"<uniform m={m}>")
