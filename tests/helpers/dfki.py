"""DFKI's material for the RealAIGym tests: its ``double_pendulum`` package (CI installs it from
the shared folder; ``.ci/run``) and its leaderboard folder. Without the package a test that
needs it is skipped saying how to install it, unless FTSM_REQUIRE_DFKI is set (CI), where
that is a failure."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: The shared folder's DFKI material (beside the checkout), if there is one.
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "dfki"
INSTALL = "pip install ../shared/dfki/src/python"


def dfki():
    """Import DFKI's ``double_pendulum`` package or skip (fail under FTSM_REQUIRE_DFKI)."""
    try:
        import double_pendulum
    except ImportError:
        if os.environ.get("FTSM_REQUIRE_DFKI"):
            pytest.fail(f"DFKI's double_pendulum package is not installed: {INSTALL}")
        pytest.skip(f"DFKI's double_pendulum package is not installed: {INSTALL}")
    return double_pendulum


def shared(*parts: str) -> Path:
    """A file of the shared DFKI folder, or skip (fail under FTSM_REQUIRE_DFKI)."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        if os.environ.get("FTSM_REQUIRE_DFKI"):
            pytest.fail(f"{path} is missing (the shared DFKI folder)")
        pytest.skip(f"{path} is missing (the shared DFKI folder)")
    return path


def entry(robot: str) -> Path:
    """DFKI's TVLQR entry file of ``robot``."""
    name = "con_ilqr_tvlqr_lqr.py" if robot == "pendubot" else "con_ilqr_tvlqr.py"
    return shared("leaderboard", robot, "robustness_v2", name)


def trajectory(robot: str) -> Path:
    """DFKI's iLQR swing-up trajectory of ``robot`` (design C.1, model 1.1)."""
    return shared("data", "trajectories", "design_C.1", "model_1.1", robot, "ilqr_1",
                  "trajectory.csv")
