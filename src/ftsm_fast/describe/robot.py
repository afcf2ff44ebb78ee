"""The one interface of a robot description: :class:`RobotSpec`, what the generator reads of a
planar arm (:class:`~ftsm_fast.describe.spec.ArmSpec`) and of a spatial chain
(:class:`~ftsm_fast.describe.chain.ChainSpec`) alike; ``family`` says which it is where the two
derivations differ."""

from __future__ import annotations

from typing import Protocol


class RobotSpec(Protocol):
    """A validated robot description.

    Attributes
    ----------
    name, source : str
        The model's name and the file it was read from.
    family : str
        ``"planar"`` or ``"chain"``.
    m : int
        Number of joints; ``joint_names`` (m,) their names, ``brakes`` (m,) which hold a brake.
    active, passive : tuple of int
        0-based indices of the actuated and the passive joints.
    param_names, param_values, param_kinds : tuple
        The flattened parameter vector: names, values and admissible kinds (P,).
    g0, f_s, f_d : float
        Gravity and the global Coulomb and viscous friction.
    inputs : tuple of str
        Every file read (hashed into the build manifest).
    """

    name: str
    source: str
    g0: float
    f_s: float
    f_d: float

    @property
    def family(self) -> str: ...

    @property
    def m(self) -> int: ...

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    @property
    def active(self) -> tuple[int, ...]: ...

    @property
    def passive(self) -> tuple[int, ...]: ...

    @property
    def brakes(self) -> tuple[bool, ...]: ...

    @property
    def param_names(self) -> tuple[str, ...]: ...

    @property
    def param_values(self) -> tuple[float, ...]: ...

    @property
    def param_kinds(self) -> tuple[str, ...]: ...

    @property
    def inputs(self) -> tuple[str, ...]: ...
