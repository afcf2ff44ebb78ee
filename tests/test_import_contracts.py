"""The layer rule (docs/architecture.md, "Layout") is enforced by import-linter's contracts in
pyproject.toml: they hold on this tree, and each fails on a copy of the tree with one deliberate
violation."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).with_name("lint-imports")


def lint(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the tree at ``root`` (its packages first on the path)."""
    env = dict(os.environ, PYTHONPATH=f"{root / 'src'}{os.pathsep}{root}")
    return subprocess.run([str(LINT), str(root / "pyproject.toml")], cwd=root, env=env,
                          capture_output=True, text=True)


def test_the_layer_contracts_hold_on_this_tree():
    proc = lint(REPO)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "Contracts: 6 kept, 0 broken." in proc.stdout


def test_the_generators_core_and_its_identification_cover_every_module_of_codegen():
    """A new module of codegen is in the core's contracts or is one the build leaves out of
    its hash (:data:`codegen.build.NOT_BUILD`: the identification and the command line)."""
    import tomllib

    from codegen.build import NOT_BUILD

    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"][
        "contracts"]
    core = set(contracts[0]["source_modules"])
    assert core == set(contracts[1]["source_modules"])
    outside = {f"codegen.{name[:-3]}" for name in NOT_BUILD}
    assert outside == set(contracts[1]["forbidden_modules"])
    modules = {f"codegen.{p.stem}" for p in (REPO / "codegen").glob("*.py")
               if p.stem != "__init__"} | {"codegen.emit"}
    assert modules == core | outside


VIOLATIONS = [
    ("src/ftsm_fast/metrics.py", "import codegen.ir",
     "The runtime never imports the generator, the describe wing or SymPy"),
    ("src/ftsm_fast/loader.py", "import ftsm_fast.spec",
     "The runtime never imports the generator, the describe wing or SymPy"),
    ("codegen/paper.py", "import ftsm_fast.loader",
     "The generator never imports the runtime's loader or simulator"),
    ("codegen/lumping.py", "import codegen.fit",
     "The generator's core never imports the identification"),
    ("src/ftsm_fast/chain.py", "import ftsm_fast.campaign",
     "The describe wing reads robot files only"),
    ("generated/arm3/kernels.py", "import numpy",
     "Generated code imports only the standard library, Numba and its llvmlite"),
    ("src/ftsm_fast/spec.py", "import ftsm_fast.urdf",
     "No import cycles within the generator or the runtime"),
    ("codegen/ir.py", "import codegen.kernels",
     "No import cycles within the generator or the runtime"),
]


@pytest.mark.parametrize("path, line, contract", VIOLATIONS, ids=[v[0] for v in VIOLATIONS])
def test_a_deliberate_violation_breaks_its_contract(tmp_path, path, line, contract):
    root = tmp_path / "tree"
    ignore = shutil.ignore_patterns("__pycache__", "*.casadi", "c")
    for part in ("src", "codegen"):
        shutil.copytree(REPO / part, root / part, ignore=ignore)
    (root / "generated").mkdir(parents=True)
    shutil.copy(REPO / "generated" / "__init__.py", root / "generated")
    shutil.copytree(REPO / "generated" / "arm3", root / "generated" / "arm3", ignore=ignore)
    shutil.copy(REPO / "pyproject.toml", root)
    assert lint(root).returncode == 0  # the copy keeps every contract
    target = root / path
    target.write_text(target.read_text() + f"\n{line}  # a deliberate violation\n")
    proc = lint(root)
    assert proc.returncode == 1, proc.stdout[-2000:]
    broken = proc.stdout.split("Broken contracts")[-1]
    assert contract in broken, proc.stdout[-3000:]
