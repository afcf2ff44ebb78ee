"""A serial chain of rigid bodies in 3-D: the description every spatial robot file becomes.

A URDF (:mod:`ftsm_fast.describe.urdf`) or a robot TOML around one is read into a
:class:`ChainSpec`:
joints in chain order from base to tip, each with the fixed transform from the previous body's
frame to the joint frame, its unit axis, and the lumped inertia of the body it moves. Geometry is
folded into the generated code as numbers; the inertial parameters stay runtime inputs (the
paper's known/unknown split, eqs. 3–5, needs them), flattened per joint i (1-based) as

    m<i>, cx<i>, cy<i>, cz<i>, ixx<i>, ixy<i>, ixz<i>, iyy<i>, iyz<i>, izz<i>, ia<i>

— mass (kg), centre of mass in the body frame (m), inertia about the centre of mass in body-frame
axes (kg m²) and the armature (reflected rotor inertia k_r² I_m, kg m² or kg, added to B's
diagonal) — then ``rc<i>`` for each joint whose description gives a rotor coupling, then
``g0, f_s, f_d`` as in the planar model. Gravity is −z of the base frame.

A joint's rotor coupling κ = k_r I_m (kg m², its sign the gear's direction) models the motor of
joint i carried by body i−1: the rotor spins at a·ω_{i−1} + k_r q̇_i about the joint axis a, so
besides its armature k_r² I_m (and its own inertia, lumped into body i−1) its kinetic energy has
the cross term κ q̇_i (a·ω_{i−1}): B_ik gains κ a·(ω_{i−1}'s column k) for every k < i
(:mod:`codegen.spatial`). DFKI's double pendulum has it (κ_2 = −g_r I_r: M12 = … − g_r I_r).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from ftsm_fast.core.parameters import BODY_FIELDS, BODY_KINDS, GLOBAL_FIELDS
from ftsm_fast.core.validation import MAX_MAGNITUDE, SpecError, field_number

#: Joint kinds of a chain (a URDF "continuous" joint is revolute without limits).
JOINT_KINDS = ("revolute", "prismatic")


#: Rotation entries within SNAP of 0 or ±1 are snapped to them (cos(π/2) rounds to 6e-17; a
#: URDF's π/2 printed to 11 digits, 1.57079632679, leaves 4.9e-12), so the generated code folds
#: structural zeros and unit axes; the model changes by at most that. Snapped so far only where
#: the result is still a rotation to rounding (:func:`snap`); elsewhere entries within
#: SNAP_ROUNDING only (an rpy of −3.1416 has a cosine 2.7e-11 off −1 beside a sine of 7e-6: that
#: cosine stays, or the frame would stop being orthonormal by 5e-11).
SNAP = 1e-10
SNAP_ROUNDING = 1e-12


def _floats(x) -> tuple[float, ...]:
    return tuple(float(v) for v in x)


def _to_targets(x: np.ndarray, tol: float) -> np.ndarray:
    out = np.array(x, float)
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < tol] = target
    return out


def snap(rotation: np.ndarray) -> np.ndarray:
    """``rotation`` (3×3) with every entry within :data:`SNAP` of 0, 1 or −1 set to it where
    the result is orthonormal to 1e-15, else with those within :data:`SNAP_ROUNDING` set."""
    out = _to_targets(rotation, SNAP)
    if np.abs(out @ out.T - np.eye(3)).max() <= 1e-15:
        return out
    return _to_targets(rotation, SNAP_ROUNDING)


def as_tuples(x: np.ndarray) -> tuple:
    """Nested tuples of Python floats (a spec holds plain numbers)."""
    return tuple(as_tuples(r) for r in x) if np.ndim(x) > 1 else _floats(x)


@dataclass(frozen=True)
class Body:
    """Rigid-body inertia: ``mass``, ``com`` (3) and ``inertia`` (3×3 about the centre of mass),
    both in the axes of the frame the body is attached to."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]

    @staticmethod
    def zero() -> Body:
        return Body(0.0, (0.0, 0.0, 0.0), ((0.0,) * 3,) * 3)

    def moved(self, rotation: np.ndarray, translation: np.ndarray) -> Body:
        """The same body seen from a frame in which its frame has pose (rotation, translation)."""
        R = np.asarray(rotation, float)
        with np.errstate(all="ignore"):  # an overflow is refused by the reader, by name
            return self._moved(R, translation)

    def _moved(self, R: np.ndarray, translation: np.ndarray) -> Body:
        return Body(self.mass, _floats(R @ np.asarray(self.com) + translation),
                    tuple(map(_floats, R @ np.asarray(self.inertia) @ R.T)))

    def __add__(self, other: Body) -> Body:
        """Two bodies in one frame lumped into one (parallel-axis theorem about the new COM)."""
        with np.errstate(all="ignore"):  # an overflow is refused by the reader, by name
            return self._lumped(other)

    def _lumped(self, other: Body) -> Body:
        mass = self.mass + other.mass
        if mass == 0.0:
            return Body(0.0, (0.0, 0.0, 0.0),
                        tuple(map(_floats, np.asarray(self.inertia) + np.asarray(other.inertia))))
        c1, c2 = np.asarray(self.com), np.asarray(other.com)
        com = (self.mass * c1 + other.mass * c2) / mass
        inertia = np.zeros((3, 3))
        for b, c in ((self, c1), (other, c2)):
            d = c - com
            inertia += np.asarray(b.inertia) + b.mass * (d @ d * np.eye(3) - np.outer(d, d))
        return Body(mass, _floats(com), tuple(map(_floats, inertia)))


@dataclass(frozen=True)
class JointSpec:
    """One joint of the chain and the body it moves.

    ``rotation`` (3×3) and ``translation`` (3) place the joint frame in the previous body's frame
    (the base frame for the first joint); the body frame is the joint frame moved by q about or
    along ``axis`` (unit, joint-frame coordinates), as in URDF.
    """

    name: str
    kind: str
    rotation: tuple[tuple[float, float, float], ...]
    translation: tuple[float, float, float]
    axis: tuple[float, float, float]
    body: Body
    armature: float = 0.0
    effort: float = float("inf")
    velocity: float = float("inf")  # speed limit, rad/s (m/s): URDF <limit velocity>
    continuous: bool = False
    passive: bool = False
    brake: bool = False
    damping: float = 0.0  # viscous friction, N m s/rad (N s/m): URDF <dynamics damping>
    friction: float = 0.0  # Coulomb friction, N m (N): URDF <dynamics friction>
    lower: float = float("-inf")  # position limits, rad (m): URDF <limit lower upper>
    upper: float = float("inf")
    #: κ = k_r I_m of the joint's rotor carried by the previous body (module docstring); None:
    #: not modelled (no parameter)
    rotor_coupling: float | None = None


@dataclass(frozen=True)
class ChainSpec:
    """A validated serial chain (joints base → tip) with its global parameters."""

    name: str
    source: str
    joints: tuple[JointSpec, ...]
    g0: float
    f_s: float = 0.0
    f_d: float = 0.0
    files: tuple[str, ...] = ()
    #: what made the passive joints passive when the description did not name them ("the URDF's
    #: <transmission> blocks"), else ""
    passive_source: str = ""
    #: the shape of every joint's Coulomb friction (:data:`~ftsm_fast.core.parameters.
    #: COULOMB_LAWS`; a robot TOML's ``coulomb_law``)
    coulomb_law: str = "tanh"

    def __post_init__(self) -> None:
        # The parameters are derived (links lumped and moved into body frames, k_r² I_m): each
        # is checked as a description number is, so no product of large values builds a robot
        # whose inertias overflowed.
        # (g0, f_s, f_d are read by field_number itself: only the bodies' are derived)
        names = self.param_names
        for k, value in enumerate(self.param_values[:len(BODY_FIELDS) * self.m]):
            if not (abs(value) <= MAX_MAGNITUDE):
                joint = self.joints[k // len(BODY_FIELDS)].name
                raise SpecError(f"{self.source}: joint '{joint}': parameter {names[k]} ="
                                f" {value:.3g}, derived from the description (links lumped"
                                f" into the body that carries them, moved into its frame),"
                                f" exceeds {MAX_MAGNITUDE:g}: positions, masses or inertias"
                                " too large")

    #: The description family (:class:`~ftsm_fast.describe.robot.RobotSpec`).
    family = "chain"

    @property
    def m(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints' names, base to tip."""
        return tuple(j.name for j in self.joints)

    @property
    def active(self) -> tuple[int, ...]:
        """0-based indices of the actuated joints."""
        return tuple(i for i, j in enumerate(self.joints) if not j.passive)

    @property
    def passive(self) -> tuple[int, ...]:
        """0-based indices of the passive joints."""
        return tuple(i for i, j in enumerate(self.joints) if j.passive)

    @property
    def brakes(self) -> tuple[bool, ...]:
        return tuple(j.brake for j in self.joints)

    @property
    def inputs(self) -> tuple[str, ...]:
        """The files the description was read from (hashed into the build manifest)."""
        return (self.source, *self.files)

    @property
    def param_names(self) -> tuple[str, ...]:
        """``m1, cx1, …, ia1, m2, …, ia<m>``, ``rc<i>`` of every joint with a rotor coupling,
        ``g0, f_s, f_d``."""
        return tuple(f"{f}{i}" for i in range(1, self.m + 1) for f in BODY_FIELDS) + tuple(
            f"rc{i}" for i in self.coupled) + GLOBAL_FIELDS

    @property
    def coupled(self) -> tuple[int, ...]:
        """The 1-based joints whose rotor coupling is modelled."""
        return tuple(i for i, j in enumerate(self.joints, start=1)
                     if j.rotor_coupling is not None)

    @property
    def param_values(self) -> tuple[float, ...]:
        out = []
        for j in self.joints:
            b, inertia = j.body, j.body.inertia
            out += [b.mass, *b.com, inertia[0][0], inertia[0][1], inertia[0][2], inertia[1][1],
                    inertia[1][2], inertia[2][2], j.armature]
        out += [self.joints[i - 1].rotor_coupling for i in self.coupled]
        return tuple(float(x) for x in out) + (self.g0, self.f_s, self.f_d)

    @property
    def param_kinds(self) -> tuple[str, ...]:
        per_joint = tuple(BODY_KINDS[f] for f in BODY_FIELDS)
        return per_joint * self.m + ("real",) * len(self.coupled) + \
            ("nonnegative",) * len(GLOBAL_FIELDS)


class InertiaWarning(UserWarning):
    """An inertia tensor that no rigid body has, kept as the description gives it."""


def physical_inertia(where: str, field: str, inertia: np.ndarray) -> None:
    """Refuse a rotational inertia that is not finite or has a principal moment < 0; warn
    (:class:`InertiaWarning`) when one moment exceeds the sum of the other two (the triangle
    inequality, which positive semidefiniteness alone does not give; tolerance 1e-9)."""
    if not np.all(np.isfinite(inertia)):
        raise SpecError(f"{where}: {field} is not finite")
    moments = np.linalg.eigvalsh(inertia)
    tol = 1e-9 * max(float(np.abs(moments).max()), 1e-300)
    if moments.min() < -tol:
        raise SpecError(f"{where}: {field} is not positive semidefinite (principal moments"
                        f" {moments.tolist()}); no mass distribution has it")
    a, b, c = moments
    if c > a + b + tol:
        # Published models do this on purpose (the PUMA 560's link 1: only the inertia about
        # its axis, the one that acts): the dynamics are well defined, MuJoCo cannot hold it.
        warnings.warn(f"{where}: {field} violates the triangle inequality (principal moments"
                      f" {moments.tolist()}: {c:g} > {a:g} + {b:g}): no rigid body has it; it is"
                      " kept as given (an effective inertia?); MuJoCo cannot hold it (the"
                      " mujoco command runs the nearest inertia it holds, and reports it)",
                      InertiaWarning, stacklevel=3)


# -- fields every spatial robot TOML shares (URDF-based and DH) --------------------------------
def joint_names(source: str, field: str, value: object, chain: ChainSpec) -> set[str]:
    """A list of distinct joint names of ``chain``, or a SpecError naming the field."""
    known = [j.name for j in chain.joints]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{source}: field '{field}' must be a list of joint names, got"
                        f" {value!r}")
    for v in value:
        if v not in known:
            raise SpecError(f"{source}: field '{field}': {v!r} is not a joint of the chain"
                            f" (joints: {', '.join(known)})")
    if len(set(value)) != len(value):
        raise SpecError(f"{source}: field '{field}' repeats a joint: {value!r}")
    return set(value)


def rotor_data(where: str, table: dict, armature: float, effort: float) -> tuple[float, float]:
    """(armature, effort) from a table's ``armature`` or ``I_m`` and ``k_r`` (armature =
    k_r² I_m, the rotor's inertia reflected through the gear) and ``effort``; defaults else."""
    if "armature" in table and ({"I_m", "k_r"} & set(table)):
        raise SpecError(f"{where}: give 'armature' or 'I_m' and 'k_r', not both")
    if "armature" in table:
        armature = field_number(where, "armature", table["armature"], kind="nonnegative")
    elif {"I_m", "k_r"} & set(table):
        if not {"I_m", "k_r"} <= set(table):
            raise SpecError(f"{where}: 'I_m' and 'k_r' come together")
        k_r = field_number(where, "k_r", table["k_r"])
        I_m = field_number(where, "I_m", table["I_m"], kind="nonnegative")
        armature = k_r * k_r * I_m
        if armature > MAX_MAGNITUDE:
            raise SpecError(f"{where}: the armature k_r² I_m = {armature:.3g} (k_r = {k_r:g},"
                            f" I_m = {I_m:g}) exceeds {MAX_MAGNITUDE:g} kg m²")
    if "effort" in table:
        effort = field_number(where, "effort", table["effort"])
    return armature, effort


def joint_overrides(where: str, table: dict, joint: JointSpec) -> JointSpec:
    """``joint`` with a robot TOML's ``[joint.<name>]`` table applied: rotor data and
    ``effort`` (:func:`rotor_data`), friction ``damping`` (viscous) and ``friction`` (Coulomb),
    and the body it moves: ``mass`` (kg), ``com`` (3, m) and ``inertia`` (``[ixx, ixy, ixz, iyy,
    iyz, izz]`` about the centre of mass, kg m²), in the body (joint) frame — the body with every
    link it carries lumped in, as an identification estimates it; ``rotor_coupling`` (κ =
    k_r I_m, kg m², any sign: the module docstring)."""
    armature, effort = rotor_data(where, table, joint.armature, joint.effort)
    coupling = joint.rotor_coupling if "rotor_coupling" not in table else field_number(
        where, "rotor_coupling", table["rotor_coupling"], kind="real")
    friction = {f: field_number(where, f, table.get(f, getattr(joint, f)), kind="nonnegative")
                for f in ("damping", "friction")}
    body = joint.body
    if {"mass", "com", "inertia"} & set(table):
        if not {"mass", "com", "inertia"} <= set(table):
            raise SpecError(f"{where}: 'mass', 'com' and 'inertia' come together (the body the"
                            " joint moves)")
        com, inertia = table["com"], table["inertia"]
        for key, value, size in (("com", com, 3), ("inertia", inertia, 6)):
            if not isinstance(value, list) or len(value) != size:
                raise SpecError(f"{where}: field '{key}' must be a list of {size} numbers, got"
                                f" {value!r}")
        c = [field_number(where, f"com[{k}]", x, kind="real") for k, x in enumerate(com)]
        i6 = [field_number(where, f"inertia[{k}]", x, kind="real") for k, x in enumerate(inertia)]
        xx, xy, xz, yy, yz, zz = i6
        matrix = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        physical_inertia(where, "inertia", matrix)
        body = Body(field_number(where, "mass", table["mass"], kind="nonnegative"), _floats(c),
                    tuple(map(_floats, matrix)))
    return replace(joint, armature=armature, effort=effort, body=body,
                   rotor_coupling=coupling, **friction)


def with_roles(chain: ChainSpec, data: dict) -> ChainSpec:
    """``chain`` with the TOML's ``passive`` and ``brake`` joints (by name) and its global
    parameters ``g0`` (default 9.81), ``f_s`` and ``f_d`` (default 0)."""
    source = chain.source
    named = "passive" in data  # else the URDF's own (its transmissions), if it says any
    passive = joint_names(source, "passive", data["passive"], chain) if named else \
        {j.name for j in chain.joints if j.passive}
    brake = joint_names(source, "brake", data.get("brake", []), chain)
    for j in sorted(brake - passive):
        raise SpecError(f"{source}: field 'brake': joint {j!r} is not passive")
    if passive == {j.name for j in chain.joints}:
        raise SpecError(f"{source}: field 'passive': every joint is passive; one must be active")
    joints = tuple(replace(j, passive=j.name in passive, brake=j.name in brake)
                   for j in chain.joints)
    globals_ = {f: field_number(source, f, data.get(f, default), kind="nonnegative")
                for f, default in (("g0", 9.81), ("f_s", 0.0), ("f_d", 0.0))}
    return replace(chain, joints=joints, passive_source="" if named else chain.passive_source,
                   **globals_)
