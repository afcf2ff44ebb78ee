"""The standard parameters π_std of a model: the regressor's column order (per joint: the
inertial fields of its family, then friction; then a chain's rotor couplings ``rc<i>``, of the
joints that have one; :mod:`codegen.regressor` derives the columns) and
π_std of a model's raw parameter vector. NumPy only: the generator's regressor and the
identification (:mod:`ftsm_fast.identify.fit`) both read it."""

from __future__ import annotations

import numpy as np

#: Standard inertial parameters per joint of a spatial chain (see the module docstring).
CHAIN_FIELDS = ("m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz", "ia")
#: Standard inertial parameters per joint of a planar arm.
PLANAR_FIELDS = ("m", "mx", "j", "mm", "im", "imk", "imkk")
#: Friction parameters per joint: viscous (N m s/rad) and Coulomb (N m).
FRICTION_FIELDS = ("fv", "fc")
#: The seed of the reproducible random states (the base parameters' stack).
SEED = 20230629


def random_states(m: int, count: int, seed: int = SEED) -> dict[str, np.ndarray]:
    """Reproducible states spread over the joint space: q, q̇, q̈ uniform in ±π, ±2, ±5."""
    rng = np.random.default_rng(seed)
    return {"q": rng.uniform(-np.pi, np.pi, (count, m)), "qd": rng.uniform(-2, 2, (count, m)),
            "qdd": rng.uniform(-5, 5, (count, m))}


def standard_values(family: str, param_names, params, friction=None) -> np.ndarray:
    """π_std of a model's raw parameter vector ``params`` (names ``param_names``), with the
    friction entries from ``friction`` (a dict ``{"fv": (m,), "fc": (m,)}``; default 0)."""
    value = dict(zip(param_names, np.asarray(params, float), strict=True))
    m = sum(1 for n in param_names if n.startswith("m") and n[1:].isdigit()) if family == "chain" \
        else sum(1 for n in param_names if n.startswith("a") and n[1:].isdigit())
    out = []
    for i in range(1, m + 1):
        v = {k[:-len(str(i))]: x for k, x in value.items()
             if k.endswith(str(i)) and k[:-len(str(i))].isidentifier()
             and not k[:-len(str(i))][-1:].isdigit()}
        if family == "chain":
            c = np.array([v["cx"], v["cy"], v["cz"]])
            Ic = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                           [v["ixz"], v["iyz"], v["izz"]]])
            Io = Ic + v["m"] * (c @ c * np.eye(3) - np.outer(c, c))
            out += [v["m"], *(v["m"] * c), Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2],
                    Io[2, 2], v["ia"]]
        else:
            out += [v["m_l"], v["m_l"] * v["l"], v["I_l"] + v["m_l"] * v["l"] ** 2, v["m_m"],
                    v["I_m"], v["I_m"] * v["k_r"], v["I_m"] * v["k_r"] ** 2]
        out += [0.0 if friction is None else float(friction[f][i - 1]) for f in FRICTION_FIELDS]
    # a chain's rotor couplings, after every joint's fields (codegen.regressor's order)
    out += [value[n] for n in param_names if n[:2] == "rc" and n[2:].isdigit()]
    return np.array(out)
