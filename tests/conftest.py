"""Shared fixtures: the symbolic arm3 model, random states and random parameters."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.describe.descriptions import load_spec


@pytest.fixture(scope="session")
def arm3_symbolic():
    from codegen.model import derive

    return derive(load_spec("arm3"))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def built_robots(tmp_path_factory):
    """Spatial robots that are not built-in, built with the documented entry point once per test
    session into one root: kinova (a URDF with continuous joints), ur5_failed_wrist (the
    example robot TOML: wrist_2_joint passive and braked) and puma560 (the example DH table)."""
    from codegen.build import build_many
    from tests.helpers.spatial import BUILTIN, EXAMPLE_PUMA, EXAMPLE_WRIST, ROBOT_FILES

    root = tmp_path_factory.mktemp("robots")
    jobs = [(path, {"name": name, "tip": tip}) for name, (path, tip) in ROBOT_FILES.items()
            if name not in BUILTIN] + [(EXAMPLE_WRIST, {}), (EXAMPLE_PUMA, {})]
    for _ in build_many(jobs, root):  # one build per core
        pass
    return root


def pytest_collection_modifyitems(config, items):
    """A test on the robots built once per session (``built_robots``: about a minute to build
    and compile) is ``slow``, whichever file it is in; every other slow test says so itself."""
    for item in items:
        if "built_robots" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)
