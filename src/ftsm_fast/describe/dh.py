"""A Denavit–Hartenberg table in a robot TOML → a :class:`~ftsm_fast.describe.chain.ChainSpec`.

Each ``[[dh]]`` row is one joint: ``a`` (m), ``alpha`` (rad), ``d`` (m), ``offset`` (rad; θ = q +
offset for a revolute joint, the fixed θ of a prismatic one, whose d = q + ``d``), ``type``
(revolute or prismatic), optional ``name`` (default joint<i>), and the link's ``mass``, ``com``
(3, m) and ``inertia`` ([ixx, ixy, ixz, iyy, iyz, izz] about the centre of mass, kg m²), both in
the row's DH link frame; optional rotor data (``armature``, or ``I_m`` and ``k_r``) and ``effort``.
``convention`` is ``"standard"`` (link frame i at the distal end: A_i = Rz(θ) Tz(d) Tx(a) Rx(α);
Spong, Siciliano, Corke's DHRobot) or ``"modified"`` (Craig: A_i = Rx(α) Tx(a) Rz(θ) Tz(d), with
a and α of the row those of the previous link).

Every row splits into a fixed transform *before* the joint's motion about/along its z axis and one
*after* it (standard: Tx(a) Rx(α); modified: none): the chain's joint i sits at "after_{i−1} ·
before_i" in body i−1's frame, and body i's inertia is moved from the DH link frame into the body
frame by "after_i". Body frames are therefore the frames just after each joint's motion, which is
where the flattened parameters (``m1, cx1, …``) of a DH model live.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ftsm_fast.core.validation import SpecError, check_table, field_number
from ftsm_fast.describe.chain import (
    Body,
    ChainSpec,
    JointSpec,
    as_tuples,
    physical_inertia,
    rotor_data,
    snap,
    with_roles,
)
from ftsm_fast.describe.spec import MAX_LINKS, check_model_name

TOML_FIELDS = ("name", "convention", "dh", "passive", "brake", "g0", "f_s", "f_d")
ROW_FIELDS = ("name", "a", "alpha", "d", "offset", "type", "mass", "com", "inertia", "armature",
              "I_m", "k_r", "effort")
CONVENTIONS = ("standard", "modified")


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class _Pose:
    """A rigid transform (R, p) composed left to right."""

    def __init__(self, R=None, p=None) -> None:
        self.R = np.eye(3) if R is None else R
        self.p = np.zeros(3) if p is None else np.asarray(p, float)

    def __matmul__(self, other: _Pose) -> _Pose:
        return _Pose(self.R @ other.R, self.R @ other.p + self.p)


def _rx(a): return _Pose(_rot("x", a))  # noqa: E704
def _rz(a): return _Pose(_rot("z", a))  # noqa: E704
def _tx(x): return _Pose(p=(x, 0.0, 0.0))  # noqa: E704
def _tz(z): return _Pose(p=(0.0, 0.0, z))  # noqa: E704


def _split(convention: str, kind: str, a: float, alpha: float, d: float, offset: float):
    """(before, after) the joint's motion for one row (see the module docstring)."""
    if convention == "standard":
        before = _tz(d) @ _rz(offset) if kind == "revolute" else _rz(offset) @ _tz(d)
        return before, _tx(a) @ _rx(alpha)
    if kind == "revolute":
        return _rx(alpha) @ _tx(a) @ _tz(d) @ _rz(offset), _Pose()
    return _rx(alpha) @ _tx(a) @ _rz(offset) @ _tz(d), _Pose()


def _vector(where: str, field: str, value: object, n: int) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise SpecError(f"{where}: field '{field}' must be a list of {n} numbers, got"
                        f" {repr(value)[:60]}")
    return [field_number(where, f"{field}[{k}]", v, kind="real") for k, v in enumerate(value)]


def chain_from_dh(data: dict, path: Path) -> ChainSpec:
    """Validate a DH robot TOML (see the module docstring); errors name file, row and field."""
    source = str(path)
    for key in data:
        if key not in TOML_FIELDS:
            raise SpecError(f"{source}: unknown field '{key}' (known: {', '.join(TOML_FIELDS)})")
    for key in ("name", "convention", "dh"):
        if key not in data:
            raise SpecError(f"{source}: missing field '{key}'")
    name = check_model_name(data["name"], source)
    convention = data["convention"]
    if convention not in CONVENTIONS:
        raise SpecError(f"{source}: field 'convention' must be one of {CONVENTIONS}, got"
                        f" {convention!r}")
    rows = data["dh"]
    if not isinstance(rows, list) or not rows or len(rows) > MAX_LINKS:
        raise SpecError(f"{source}: field 'dh' must hold 1 to {MAX_LINKS} [[dh]] rows, got"
                        f" {repr(rows)[:60]}")
    joints, after_prev = [], _Pose()
    for i, row in enumerate(rows, start=1):
        where = f"{source}: [[dh]] row {i}"
        check_table(where, row, ROW_FIELDS)
        for key in ("a", "alpha", "d", "type", "mass", "com", "inertia"):
            if key not in row:
                raise SpecError(f"{where}: missing field '{key}'")
        kind = row["type"]
        if kind not in ("revolute", "prismatic"):
            raise SpecError(f"{where}: field 'type' must be 'revolute' or 'prismatic', got"
                            f" {kind!r}")
        a, alpha, d = (field_number(where, f, row[f], kind="real") for f in ("a", "alpha", "d"))
        offset = field_number(where, "offset", row.get("offset", 0.0), kind="real")
        mass = field_number(where, "mass", row["mass"], kind="nonnegative")
        com = _vector(where, "com", row["com"], 3)
        ixx, ixy, ixz, iyy, iyz, izz = _vector(where, "inertia", row["inertia"], 6)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        physical_inertia(where, "field 'inertia'", inertia)
        before, after = _split(convention, kind, a, alpha, d, offset)
        at = after_prev @ before
        body = Body(mass, tuple(com), as_tuples(inertia)).moved(after.R, after.p)
        armature, effort = rotor_data(where, row, 0.0, math.inf)
        joint_name = row.get("name", f"joint{i}")
        if not isinstance(joint_name, str) or not joint_name:
            raise SpecError(f"{where}: field 'name' must be a non-empty string")
        joints.append(JointSpec(name=joint_name, kind=kind, rotation=as_tuples(snap(at.R)),
                                translation=as_tuples(at.p), axis=(0.0, 0.0, 1.0), body=body,
                                armature=armature, effort=effort))
        after_prev = after
    if len({j.name for j in joints}) != len(joints):
        raise SpecError(f"{source}: joint names repeat: {[j.name for j in joints]}")
    return with_roles(ChainSpec(name=name, source=source, joints=tuple(joints), g0=9.81), data)
