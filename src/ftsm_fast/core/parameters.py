"""The layout of a model's flattened parameter vector and its validation: what the robot readers
write into a manifest and what the runtime reads and checks (overrides, drawn plants). Imports
nothing of the project but :mod:`ftsm_fast.core.validation`.

Planar arm (:mod:`ftsm_fast.describe.spec`): per link i the fields :data:`LINK_FIELDS`, then
:data:`GLOBAL_FIELDS`. Spatial chain (:mod:`ftsm_fast.describe.chain`): per joint i the fields
:data:`BODY_FIELDS`, then :data:`GLOBAL_FIELDS`.
"""

from __future__ import annotations

from ftsm_fast.core.validation import SpecError, field_number

#: Per-link fields of a planar arm, in the order of the flattened parameter vector.
LINK_FIELDS = ("a", "l", "m_l", "I_l", "m_m", "I_m", "k_r")
#: The admissible values of each link field: a link has length, mass and a centre of mass
#: beyond its joint; a point mass (I_l = 0) and a joint without a motor (m_m = I_m = 0, as
#: DFKI's double pendulum) are allowed, and a gear ratio of either sign: a rotor turning
#: against its joint (k_r < 0; the double pendulum's elbow rotor, k_r = -gr).
LINK_KINDS = {"a": "positive", "l": "positive", "m_l": "positive", "I_l": "nonnegative",
              "m_m": "nonnegative", "I_m": "nonnegative", "k_r": "real"}
#: Global fields, appended after the per-link (or per-joint) ones.
GLOBAL_FIELDS = ("g0", "f_s", "f_d")
#: Per-joint inertial fields, in the order of the flattened parameter vector.
BODY_FIELDS = ("m", "cx", "cy", "cz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz", "ia")
#: The admissible values of each field (:data:`ftsm_fast.core.validation.PARAM_KINDS`). A mass may
#: be
#: 0 (a URDF link without <inertial>); a singular B is then the step's fault 2, not a crash.
BODY_KINDS = {"m": "nonnegative", "cx": "real", "cy": "real", "cz": "real",
              "ixx": "nonnegative", "ixy": "real", "ixz": "real", "iyy": "nonnegative",
              "iyz": "real", "izz": "nonnegative", "ia": "nonnegative"}
#: The velocity scale v_c of the smooth Coulomb friction f_c tanh(q̇ / v_c) of a joint (rad/s or
#: m/s): within 1 % of f_c sign(q̇) beyond |q̇| = 2.65 v_c.
COULOMB_VELOCITY = 0.01
#: The shapes s(q̇) of a joint's Coulomb friction f_c s(q̇) a model may carry (f_c is its
#: largest torque in each): ``tanh`` (q̇ / v_c, the default), ``atan`` ((2/π) atan(k q̇), k =
#: :data:`COULOMB_SLOPE`: DFKI's plant, whose c_f is (2/π) f_c) and ``sign``.
COULOMB_LAWS = ("tanh", "atan", "sign")
#: The slope k of DFKI's smooth Coulomb friction c_f atan(k q̇) (its ``plant.py``; s/rad).
COULOMB_SLOPE = 100


def coulomb_shape(law: str, qd, vc: float = COULOMB_VELOCITY):
    """s(q̇) of the Coulomb law ``law`` (:data:`COULOMB_LAWS`) for joint velocities ``qd`` (any
    shape; NumPy)."""
    import numpy as np

    if law == "tanh":
        return np.tanh(np.asarray(qd) / vc)
    if law == "atan":
        return (2 / np.pi) * np.arctan(COULOMB_SLOPE * np.asarray(qd))
    if law == "sign":
        return np.sign(qd)
    raise ValueError(f"coulomb law must be one of {', '.join(COULOMB_LAWS)}, got {law!r}")
#: A chain body's inertia entries by flattened-parameter stem.
INERTIA_ENTRIES = {(0, 0): "ixx", (0, 1): "ixy", (0, 2): "ixz", (1, 1): "iyy", (1, 2): "iyz",
                   (2, 2): "izz"}


def validate_params(names: tuple[str, ...], values: tuple[float, ...], overrides: dict | None,
                    source: str = "params", kinds: tuple[str, ...] | None = None,
                    defaults_source: str | None = None) -> tuple[float, ...]:
    """Apply ``overrides`` (flattened name → value) to a parameter vector, validating each.

    ``kinds`` (one of :data:`ftsm_fast.core.validation.PARAM_KINDS` per name) says which values are
    admissible; without it, the planar rule: per-link fields as :data:`LINK_KINDS`, ``g0``,
    ``f_s``, ``f_d`` finite and >= 0; every magnitude at most
    :data:`~ftsm_fast.core.validation.MAX_MAGNITUDE`. An unknown name lists the known ones. With
    ``defaults_source`` (what ``values`` were read from: a manifest) the values that are not
    overridden are validated too, and errors about them name that source.
    """
    kind = dict(zip(names, kinds, strict=True)) if kinds is not None else {
        n: "nonnegative" if n in GLOBAL_FIELDS else LINK_KINDS[n.rstrip("0123456789")]
        for n in names}
    out = dict(zip(names, values, strict=True))
    if overrides is not None and not isinstance(overrides, dict):
        raise SpecError(f"{source}: must be a dict of parameter name → value, got"
                        f" {type(overrides).__name__}")
    for key, value in (overrides or {}).items():
        if key not in out:
            raise SpecError(f"{source}: unknown parameter '{key}' (known: {', '.join(names)})")
        out[key] = field_number(source, key, value, kind=kind[key])
    if defaults_source is not None:
        for key in out.keys() - set(overrides or {}):
            out[key] = field_number(defaults_source, key, out[key], kind=kind[key])
    return tuple(out[n] for n in names)
