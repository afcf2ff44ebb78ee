"""A step kernel run on a dict of inputs, through Numba or CasADi, and a relative closeness."""

from __future__ import annotations

import numpy as np

#: A step kernel's inputs, in its argument order.
STEP_INPUTS = ("t", "q", "qd", "state", "q_ref", "qd_ref", "qdd_ref", "e0", "gains", "params", "dt")
#: The relative tolerance of :func:`close` (to the larger of max |b| and 1).
RTOL = 1e-12


def close(a, b, rtol=RTOL):
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    scale = max(np.max(np.abs(b)), 1.0)
    return np.max(np.abs(a - b)) <= rtol * scale


def run_numba_step(model, x, lumped: bool = False):
    """The Numba ``step`` (``lumped``: its twin, fed ``model.lump(x["params"])``) on ``x``."""
    name = model.lumped_twin("step") if lumped else "step"
    u, state_next, diag, fault = model.output_buffers(name)
    args = [model.lump(x[k]) if lumped and k == "params" else x[k] for k in STEP_INPUTS]
    getattr(model.kernels, name)(*args, u, state_next, diag, fault)
    return dict(u=u, state_next=state_next, diag=diag, fault=int(fault[0]))


def run_casadi_step(model, x):
    res = model.kernel("step").call({name: x[name] for name in STEP_INPUTS})
    return {k: np.array(v, dtype=float).ravel() for k, v in res.items()}
