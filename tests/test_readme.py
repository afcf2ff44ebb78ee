"""The README's errata table is the current output of `python -m codegen check-paper`, and its
test command is the one .ci/run runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_readme_errata_table_is_the_commands_output():
    table = subprocess.run([sys.executable, "-m", "codegen", "check-paper"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.strip()
    assert table in (REPO / "README.md").read_text()


def test_ci_runs_the_readme_test_command():
    readme = (REPO / "README.md").read_text().splitlines()
    cmd = next(line.strip() for line in readme if line.strip().startswith("python -m pytest"))
    assert cmd in (REPO / ".ci" / "run").read_text()
