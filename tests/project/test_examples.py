"""Every script of examples/python/ runs as a user runs it (its own process, from another
working folder) and its own checks of what it shows hold."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "python"
#: the ones that build a robot or start a Dask cluster
SLOW = {"own_robot.py", "campaign.py", "identify.py"}


@pytest.mark.parametrize("script", [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW
                                    else p for p in sorted(EXAMPLES.glob("*.py"))],
                         ids=lambda p: p.name)
def test_example_runs_and_its_checks_hold(script, tmp_path):
    proc = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], cwd=tmp_path,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip()


def test_every_example_is_shown_in_the_docs():
    page = (EXAMPLES.parent.parent / "docs" / "examples.md").read_text()
    for script in EXAMPLES.glob("*.py"):
        assert f"../examples/python/{script.name}" in page, script.name
