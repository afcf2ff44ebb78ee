"""Random parameters and states of the planar arm for the tests."""

from __future__ import annotations

import numpy as np

from ftsm_fast.core.parameters import LINK_FIELDS


def random_params(rng: np.random.Generator, m: int, *, unit_gear: bool = False) -> dict:
    """Random positive link/motor parameters (k_r = 1 where the engines need it)."""
    p = {}
    for i in range(1, m + 1):
        for f in LINK_FIELDS:
            p[f"{f}{i}"] = float(rng.uniform(0.2, 3.0))
        if unit_gear:
            p[f"k_r{i}"] = 1.0
        else:
            p[f"k_r{i}"] = float(rng.uniform(1.0, 100.0))
    p.update(g0=float(rng.uniform(1.0, 20.0)), f_s=0.0, f_d=0.0)
    return p


def random_state(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-np.pi, np.pi, m), rng.uniform(-3.0, 3.0, m)
