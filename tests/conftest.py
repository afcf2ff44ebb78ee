"""Shared fixtures: the symbolic arm3 model, random states and random parameters."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/reference_dynamics.py

from ftsm_fast.core.parameters import LINK_FIELDS  # noqa: E402
from ftsm_fast.describe.descriptions import load_spec  # noqa: E402


@pytest.fixture(scope="session")
def arm3_symbolic():
    from codegen.model import derive

    return derive(load_spec("arm3"))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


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


@pytest.fixture(scope="session")
def built_robots(tmp_path_factory):
    """Spatial robots that are not built-in, built with the documented entry point once per test
    session into one root: kinova (a URDF with continuous joints), ur5_failed_wrist (the
    example robot TOML: wrist_2_joint passive and braked) and puma560 (the example DH table)."""
    from spatial_helpers import BUILTIN, EXAMPLE_PUMA, EXAMPLE_WRIST, ROBOT_FILES

    from codegen.build import build_many

    root = tmp_path_factory.mktemp("robots")
    jobs = [(path, {"name": name, "tip": tip}) for name, (path, tip) in ROBOT_FILES.items()
            if name not in BUILTIN] + [(EXAMPLE_WRIST, {}), (EXAMPLE_PUMA, {})]
    for _ in build_many(jobs, root):  # one build per core
        pass
    return root


def pytest_collection_modifyitems(config, items):
    """Tests on the robots built once per session (``built_robots``: about a minute to build
    and compile) and on the campaigns run on a local Dask cluster (test_campaign's
    ``reference``) are ``slow``."""
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if "built_robots" in fixtures or ("reference" in fixtures
                                          and item.module.__name__ == "test_campaign"):
            item.add_marker(pytest.mark.slow)
