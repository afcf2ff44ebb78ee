"""Independent engines the tests and benchmarks compare a built model with: Pinocchio (PyPI
``pin``) built from the same flattened parameter vector, and MuJoCo from the product's MJCF
(:mod:`ftsm_fast.embed.mjcf`). Not a runtime dependency: nothing of the product imports
this package.
"""

from __future__ import annotations

import numpy as np

from ftsm_fast.embed.mjcf import rigid_links


def pinocchio_model(m: int, names: tuple[str, ...], values, g0: float | None = None):
    """A ``pinocchio.Model`` of the planar arm: revolute z joints, gravity along −y."""
    import pinocchio as pin

    p = dict(zip(names, values, strict=True))
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -float(p["g0"] if g0 is None else g0), 0.0])
    parent, offset = 0, 0.0
    for i, link in enumerate(rigid_links(m, names, values), start=1):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        model.appendBodyToJoint(
            jid, pin.Inertia(link["m_l"], np.array([link["l"], 0.0, 0.0]),
                             np.diag([link["I_l"]] * 3)), pin.SE3.Identity())
        model.appendBodyToJoint(
            jid, pin.Inertia(link["m_m"], np.zeros(3), np.diag([link["I_m"]] * 3)),
            pin.SE3.Identity())
        parent, offset = jid, link["a"]
    return model
