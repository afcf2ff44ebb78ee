"""DFKI's double pendulum beside our identification: the lab's plant as a torque model, an
identified model written as the lab's ``model_parameters.yml``, and the lab's own identification
procedure refit on the same logs.

The lab's plant (``double_pendulum/model/plant.py``; q = 0 hangs down):
τ = M q̈ + C q̇ − G + F with M11 = I1 + I2 + m2 l1² + 2 m2 l1 r2 cos q2 + (gr² + 1) Ir,
M12 = I2 + m2 l1 r2 cos q2 − gr Ir, M22 = I2 + gr² Ir, C q̇ = (−2h q̇1 q̇2 − h q̇2², h q̇1²) with
h = m2 l1 r2 sin q2, G1 = −g (m1 r1 sin q1 + m2 (l1 sin q1 + r2 sin(q1 + q2))),
G2 = −g m2 r2 sin(q1 + q2) and F_i = b_i q̇_i + cf_i atan(k q̇_i), k = :data:`COULOMB_SLOPE`.

The lab's identification (``double_pendulum/system_identification``; the parameters, bounds and
start of its published identification script, written for design A.0, with C.1's lengths):
per log, its Butterworth smoothing (order 3, Wn = 0.02, ``filtfilt``) and the regressor of the
ten parameters :data:`REFIT_PARAMETERS` with g, gr, l1, l2 fixed; SciPy's bounded
``least_squares`` on the stacked logs, rescaled to the bounds :data:`REFIT_BOUNDS` from the start
:data:`REFIT_START`. :func:`refit` runs the lab's own functions (DFKI's ``double_pendulum``
package) on the logs given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftsm_fast.core.parameters import COULOMB_SLOPE
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import YAML_FIELDS, DoublePendulum

#: The ten parameters the lab's identification fits, in its order.
REFIT_PARAMETERS = ("m1r1", "I1", "cf1", "b1", "Ir", "m2r2", "m2", "I2", "cf2", "b2")
#: The lab's bounds of :data:`REFIT_PARAMETERS` (lower, upper).
REFIT_BOUNDS = ((0.01, 0.01, 0.0, 0.0, 0.0, 0.01, 0.01, 0.01, 0.0, 0.0),
                (0.5, 0.2, 0.5, 0.5, 0.003, 0.5, 1.0, 0.2, 0.5, 0.5))
#: The lab's start: m1 = 0.5, m2 = 0.6, I1 = 0.05, I2 = 0.02, r1 = 0.3, r2 = 0.2, cf1 = 0.093,
#: b1 = 0.001, cf2 = 0.078, b2 = 0.001, Ir = 6.287e-5.
REFIT_START = (0.3 * 0.5, 0.05, 0.093, 0.001, 6.287203962819607e-05, 0.2 * 0.6, 0.6, 0.02,
               0.078, 0.001)


def plant_torque(p: DoublePendulum, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 coulomb: np.ndarray | None = None) -> np.ndarray:
    """τ (N, 2) of the lab's plant (module docstring) for ``p`` at q, q̇, q̈ (N, 2) each;
    ``coulomb`` (N, 2) replaces atan(k q̇) (e.g. that term filtered as a measured τ was)."""
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    (I1, I2), (m1, m2), (l1, _), (r1, r2) = p.I, p.m, p.l, p.r
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    M11 = I1 + I2 + m2 * l1 ** 2 + 2 * m2 * l1 * r2 * c2 + (p.gr ** 2 + 1) * p.Ir
    M12 = I2 + m2 * l1 * r2 * c2 - p.gr * p.Ir
    M22 = I2 + p.gr ** 2 * p.Ir
    h = m2 * l1 * r2 * s2
    s1, s12 = np.sin(q[:, 0]), np.sin(q[:, 0] + q[:, 1])
    G1 = -p.g * (m1 * r1 * s1 + m2 * (l1 * s1 + r2 * s12))
    G2 = -p.g * m2 * r2 * s12
    atan = np.arctan(COULOMB_SLOPE * qd) if coulomb is None else coulomb
    F = np.asarray(p.b) * qd + np.asarray(p.cf) * atan
    tau1 = M11 * qdd[:, 0] + M12 * qdd[:, 1] - 2 * h * qd[:, 0] * qd[:, 1] - h * qd[:, 1] ** 2 - G1
    tau2 = M12 * qdd[:, 0] + M22 * qdd[:, 1] + h * qd[:, 0] ** 2 - G2
    return np.column_stack([tau1, tau2]) + F


def from_model(model, reference: DoublePendulum) -> DoublePendulum:
    """The lab's parameter set of a built double-pendulum ``model`` in the lab's conventions
    (joint 1 the shoulder, q = 0 hanging down) whose rigid-body torques are the model's: from
    its B at q2 = 0, π/2, π and its gravity torques, h = m2 l1 r2 = (B12(0) − B12(π))/2,
    g m2 r2 = τ_g2(0, π/2), g (m1 r1 + m2 l1) = τ_g1(π/2, −π/2), so l1 = g h / (g m2 r2); the
    masses are the model's (only m r enters the torques: I1 takes the rest). A chain's
    armature ia_i adds to B_ii alone; in the lab's form Ir = (B22 − B12(π/2)) / (gr² + gr),
    then I2 = B12(π/2) + gr Ir and I1 what makes B11(π/2). Friction: b the viscous, cf =
    (2/π) f_c (the same largest torque: exact for a model of ``coulomb_law = "atan"``, the
    lab's law; else the shape differs). The gear ratio, l2, g and the torque limits are
    ``reference``'s."""
    if model.m != 2:
        raise SpecError(f"a DFKI parameter set is a double pendulum's: {model.name} has"
                        f" {model.m} joints")
    gr, g = reference.gr, reference.g
    B = {q2: model.mass_matrix([0.0, q2]) for q2 in (0.0, np.pi / 2, np.pi)}
    h = (B[0.0][0, 1] - B[np.pi][0, 1]) / 2
    m2r2 = model.gravity([0.0, np.pi / 2])[1] / g
    mass = dict(zip(model.param_names, model.params, strict=True))
    m1, m2 = mass.get("m1", reference.m[0]), mass.get("m2", reference.m[1])
    l1 = h / m2r2
    m1r1 = model.gravity([np.pi / 2, -np.pi / 2])[0] / g - m2 * l1
    Ir = (B[np.pi / 2][1, 1] - B[np.pi / 2][0, 1]) / (gr ** 2 + gr)
    I2 = B[np.pi / 2][0, 1] + gr * Ir
    I1 = B[np.pi / 2][0, 0] - I2 - m2 * l1 ** 2 - (gr ** 2 + 1) * Ir
    fr = model.friction
    return reference.replace(m=(m1, m2), l=(l1, reference.l[1]), r=(m1r1 / m1, m2r2 / m2),
                             I=(I1, I2), Ir=Ir, b=tuple(map(float, fr["viscous"])),
                             cf=tuple(float(c) * 2 / np.pi for c in fr["coulomb"]),
                             source=f"identified model {model.name}")


def mapping_error(model, p: DoublePendulum, states: int = 200) -> float:
    """The largest difference (N m) of the rigid-body torques of ``model`` and of the lab's
    plant of ``p`` (:func:`from_model`) over random states (seeded): 0 to rounding when the
    model's centres of mass lie on its links' lines, as the lab's plant has them."""
    from ftsm_fast.core.standard import random_states

    s = random_states(2, states, seed=3)
    fr = model.friction
    ours = model.inverse_dynamics(s["q"], s["qd"], s["qdd"]) - fr["viscous"] * s["qd"] \
        - fr["coulomb"] * np.tanh(s["qd"] / fr["vc"])
    theirs = plant_torque(p.replace(b=(0.0, 0.0), cf=(0.0, 0.0)), s["q"], s["qd"], s["qdd"])
    return float(np.max(np.abs(ours - theirs)))


def write_parameters(p: DoublePendulum, path: Path) -> Path:
    """``path``: ``p`` as the lab's flat ``model_parameters.yml`` (:data:`YAML_FIELDS`)."""
    values = {"m1": p.m[0], "m2": p.m[1], "l1": p.l[0], "l2": p.l[1], "r1": p.r[0],
              "r2": p.r[1], "I1": p.I[0], "I2": p.I[1], "Ir": p.Ir, "gr": p.gr, "b1": p.b[0],
              "b2": p.b[1], "cf1": p.cf[0], "cf2": p.cf[1], "g": p.g, "tl1": p.tl[0],
              "tl2": p.tl[1]}
    path.write_text("".join(f"{key}: {float(values[key])!r}\n" for key in YAML_FIELDS))
    return path


def require_package():
    """DFKI's ``build_identification_matrices`` (its package imported), or a SpecError saying
    how to install it."""
    try:
        from double_pendulum.system_identification.dynamics import (
            build_identification_matrices,
        )
    except ImportError:
        raise SpecError("the comparison with DFKI's identification needs DFKI's double_pendulum"
                        " package (pip install its src/python folder)") from None
    return build_identification_matrices


def refit_matrices(paths: list[Path], reference: DoublePendulum) -> list[tuple[np.ndarray,
                                                                                np.ndarray]]:
    """Per log of ``paths`` (the lab's CSV columns: ``time``, ``pos_meas1/2``, ``vel_meas1/2``,
    ``tau_meas1/2``): the lab's measured torques Q (2N, 1) and regressor φ (2N, 10) of
    :data:`REFIT_PARAMETERS`, by the lab's ``build_identification_matrices`` (its smoothing
    included), g, gr, l1, l2 ``reference``'s."""
    build_identification_matrices = require_package()
    fixed = {"g": reference.g, "gr": reference.gr, "l1": reference.l[0], "l2": reference.l[1]}
    out = []
    for path in paths:
        Q, phi, _ = build_identification_matrices(dict(fixed), list(REFIT_PARAMETERS),
                                                  [str(path)])
        out.append((Q, phi))
    return out


def refit(matrices: list[tuple[np.ndarray, np.ndarray]], reference: DoublePendulum
          ) -> DoublePendulum:
    """The lab's identification on the stacked logs ``matrices`` (:func:`refit_matrices`): its
    loss and its bounded least squares, rescaled to the bounds; the parameter set the lab's
    script writes from it (m1 = m1r1 / l1, r1 = l1; r2 = m2r2 / m2), the rest
    ``reference``'s."""
    from double_pendulum.system_identification.loss import errfunc
    from double_pendulum.utils.optimization import solve_least_squares

    Q = np.concatenate([m[0] for m in matrices])
    phi = np.concatenate([m[1] for m in matrices])
    bounds = np.asarray(REFIT_BOUNDS)
    loss = errfunc(Q, phi, bounds, True, False)
    x0 = loss.rescale_pars(np.asarray(REFIT_START))
    raw = _quietly(solve_least_squares, loss, x0, np.array([[0.0] * 10, [1.0] * 10]), 100000)
    x = dict(zip(REFIT_PARAMETERS, loss.unscale_pars(raw), strict=True))
    l1 = reference.l[0]
    return reference.replace(m=(x["m1r1"] / l1, x["m2"]), r=(l1, x["m2r2"] / x["m2"]),
                             I=(x["I1"], x["I2"]), Ir=x["Ir"], b=(x["b1"], x["b2"]),
                             cf=(x["cf1"], x["cf2"]), source="DFKI's identification, refit")


def _quietly(fn, *args):
    """``fn(*args)`` with its prints (the lab's functions print their progress) swallowed."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args)
