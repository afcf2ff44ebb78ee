"""DFKI's double pendulum (RealAIGym): a ``model_parameters.yml`` → :class:`DoublePendulum` → the
planar-arm description our generator derives (:mod:`ftsm_fast.describe.spec`).

DFKI's parameters (``double_pendulum.model.model_parameters``): per link i the mass m_i, length
l_i, centre-of-mass distance r_i, inertia I_i about joint i's axis, viscous b_i and Coulomb cf_i
friction (F_i = b_i q̇_i + cf_i atan(100 q̇_i): cf is π/2 short of the Coulomb torque) and torque
limit tl_i; globally g and one motor type at both joints, rotor inertia Ir and gear ratio gr.

As a planar arm (Siciliano §7.2): a_i = l_i, l_i = r_i, m_l,i = m_i, I_l,i = I_i − m_i r_i²
(centroidal), m_m,i = 0 (DFKI's model has no motor mass), I_m,i = Ir, k_r1 = gr and k_r2 = −gr:
the elbow's rotor rides on link 1 and turns against joint 2, which is what DFKI's mass matrix
says (B_12 = I_2 + m_2 l_1 r_2 cos q_2 − gr Ir). Angles: DFKI's q_1 = 0 hangs down, ours lies
along x with gravity along −y, so q_1 (ours) = q_1 (DFKI) − π/2 (:data:`Q1_OFFSET`); q_2 is
the same. Friction is no part of the rigid-body model: the protocol's plant adds it per joint.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from ftsm_fast.core.parameters import GLOBAL_FIELDS, LINK_FIELDS
from ftsm_fast.core.validation import SpecError, field_number

#: The two ways the leaderboard runs the double pendulum, and the joint each leaves passive
#: (0-based).
ROBOTS = {"pendubot": 1, "acrobot": 0}
#: Our q_1 minus DFKI's (rad).
Q1_OFFSET = -math.pi / 2
#: The fields of DFKI's ``model_parameters.yml`` and the kind of value each takes.
YAML_FIELDS = {"m1": "positive", "m2": "positive", "l1": "positive", "l2": "positive",
               "r1": "positive", "r2": "positive", "I1": "positive", "I2": "positive",
               "Ir": "nonnegative", "gr": "positive", "b1": "real", "b2": "real",
               "cf1": "real", "cf2": "real", "g": "nonnegative", "tl1": "nonnegative",
               "tl2": "nonnegative"}


@dataclass(frozen=True)
class DoublePendulum:
    """DFKI's parameter set of a double pendulum (module docstring; SI units).

    Pairs are (joint 1, joint 2). ``source`` names where the values came from (error messages).
    """

    m: tuple[float, float]
    l: tuple[float, float]  # noqa: E741 - DFKI's name
    r: tuple[float, float]
    I: tuple[float, float]  # noqa: E741 - DFKI's name
    Ir: float
    gr: float
    b: tuple[float, float]
    cf: tuple[float, float]
    g: float
    tl: tuple[float, float]
    source: str = "<parameters>"

    def replace(self, **changes) -> DoublePendulum:
        """A copy with ``changes`` (field → value; pairs as 2-tuples)."""
        return dataclasses.replace(self, **changes)

    def centroidal_inertia(self, i: int) -> float:
        """I_l,i = I_i − m_i r_i²: link i's inertia about its centre of mass (may be < 0 for a
        set no body has, such as the protocol's m1r1 sweep, which moves r_1 and keeps I_1)."""
        return self.I[i] - self.m[i] * self.r[i] ** 2

    def planar_values(self) -> tuple[float, ...]:
        """The planar arm's flattened parameter vector (``describe.spec.param_names(2)``:
        per link a, l, m_l, I_l, m_m, I_m, k_r, then g0, f_s, f_d with f_s = f_d = 0)."""
        values = []
        for i, k_r in enumerate((self.gr, -self.gr)):
            link = {"a": self.l[i], "l": self.r[i], "m_l": self.m[i],
                    "I_l": self.centroidal_inertia(i), "m_m": 0.0, "I_m": self.Ir, "k_r": k_r}
            values += [link[f] for f in LINK_FIELDS]
        glob = {"g0": self.g, "f_s": 0.0, "f_d": 0.0}
        return tuple(values + [glob[f] for f in GLOBAL_FIELDS])

    def description(self, robot: str, name: str | None = None) -> dict:
        """The planar-arm description (what :func:`~ftsm_fast.describe.spec.spec_from_dict`
        reads, :func:`~ftsm_fast.describe.toml_writer.robot_toml` writes) of the double
        pendulum run as ``robot`` (:data:`ROBOTS`): its passive joint has no brake."""
        passive = check_robot(robot)
        values = self.planar_values()
        per = len(LINK_FIELDS)
        links = [dict(zip(LINK_FIELDS, values[i * per:(i + 1) * per], strict=True))
                 for i in range(2)]
        for i, link in enumerate(links):
            if link["I_l"] < 0:
                raise SpecError(f"{self.source}: I{i + 1} = {self.I[i]!r} is below m{i + 1}"
                                f" r{i + 1}^2 = {self.m[i] * self.r[i] ** 2!r}: no body has it")
        return {"name": name or robot, "g0": self.g, "f_s": 0.0, "f_d": 0.0,
                "passive": [passive + 1], "link": links}


def check_robot(robot: object) -> int:
    """The passive joint (0-based) of ``robot``, one of :data:`ROBOTS`, or a SpecError."""
    if robot not in ROBOTS:
        raise SpecError(f"robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
    return ROBOTS[robot]


def read_parameters(path: str | Path) -> DoublePendulum:
    """DFKI's ``model_parameters.yml`` (flat ``key: value`` lines, :data:`YAML_FIELDS`) →
    :class:`DoublePendulum`; a missing, unknown or bad field is a SpecError naming the file,
    the field and the value."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the model parameters ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: not YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise SpecError(f"{path}: must map DFKI's parameter names to numbers, got"
                        f" {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - set(YAML_FIELDS))
    if unknown:
        raise SpecError(f"{path}: unknown field '{unknown[0]}' (known: {', '.join(YAML_FIELDS)})")
    v = {}
    for key, kind in YAML_FIELDS.items():
        if key not in data:
            raise SpecError(f"{path}: missing field '{key}'")
        v[key] = field_number(str(path), key, data[key], kind=kind)
    return DoublePendulum(m=(v["m1"], v["m2"]), l=(v["l1"], v["l2"]), r=(v["r1"], v["r2"]),
                          I=(v["I1"], v["I2"]), Ir=v["Ir"], gr=v["gr"], b=(v["b1"], v["b2"]),
                          cf=(v["cf1"], v["cf2"]), g=v["g"], tl=(v["tl1"], v["tl2"]),
                          source=str(path))
