"""The dynamics of any description: a planar arm (:mod:`codegen.model`) or a spatial chain
(:mod:`codegen.spatial`)."""

from __future__ import annotations

from codegen.model import Dynamics, derive
from codegen.spatial import derive_chain
from ftsm_fast.describe.robot import RobotSpec


def derive_any(spec: RobotSpec) -> Dynamics:
    """The symbolic dynamics of ``spec`` (an :class:`~ftsm_fast.describe.spec.ArmSpec` or a
    :class:`~ftsm_fast.describe.chain.ChainSpec`)."""
    return derive_chain(spec) if spec.family == "chain" else derive(spec)
