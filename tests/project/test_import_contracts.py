"""The layer rule (docs/architecture.md, "Layout") is enforced by import-linter's contracts in
pyproject.toml: they hold on this tree, and each fails on a copy of the tree with one deliberate
violation."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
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


def import_circles(root: Path) -> list[list[str]]:
    """The import circles (strongly connected sets of modules) among the packages of the tree
    at ``root``: every import, also inside functions and under ``TYPE_CHECKING`` (grimp's
    graph, in a child process so the tree's own packages are the ones read). A package's
    ``__init__`` importing its own submodules is not a circle of design and is left out."""
    code = f"""
import json, sys
sys.path[:0] = [{str(root / "src")!r}, {str(root)!r}]
import grimp
graph = grimp.build_graph("ftsm_fast", "codegen", "benchmarks", cache_dir=None,
                          exclude_type_checking_imports=False)
edges = {{m: sorted(t for t in graph.find_modules_directly_imported_by(m)
                   if not t.startswith(m + ".")) for m in graph.modules}}
print(json.dumps(edges))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    edges = json.loads(proc.stdout)
    # Tarjan's strongly connected components
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_itself_around_a_circle():
    assert import_circles(REPO) == []


def test_an_import_under_type_checking_that_closes_a_circle_is_found(tmp_path):
    root = tmp_path / "tree"
    ignore = shutil.ignore_patterns("__pycache__", "*.casadi", "c", "csrc", "robot_files")
    for part in ("src", "codegen", "benchmarks"):
        shutil.copytree(REPO / part, root / part, ignore=ignore)
    validation = root / "src/ftsm_fast/core/validation.py"
    validation.write_text(validation.read_text() + "\nfrom typing import TYPE_CHECKING\n"
                          "if TYPE_CHECKING:\n    from ftsm_fast.core.loader import Model\n")
    circles = import_circles(root)
    assert len(circles) == 1
    assert {"ftsm_fast.core.validation", "ftsm_fast.core.loader"} <= set(circles[0])


VIOLATIONS = [
    ("src/ftsm_fast/sim/metrics.py", "import codegen.ir",
     "The runtime never imports the generator, the describe wing or SymPy"),
    ("src/ftsm_fast/core/loader.py", "import ftsm_fast.describe.spec",
     "The runtime never imports the generator, the describe wing or SymPy"),
    ("src/ftsm_fast/identify/fit.py", "import codegen.regressor",
     "Identification, deployment and RealAIGym build models in a child process"),
    ("src/ftsm_fast/deploy/report.py", "import sympy",
     "Identification, deployment and RealAIGym build models in a child process"),
    ("codegen/paper.py", "import ftsm_fast.core.loader",
     "The generator reads descriptions and the core's readers, never the runtime"),
    ("codegen/lumping.py", "import ftsm_fast.identify.fit",
     "The generator reads descriptions and the core's readers, never the runtime"),
    ("src/ftsm_fast/describe/chain.py", "import sympy",
     "The describe wing reads robot files only"),
    ("src/ftsm_fast/describe/chain.py", "import ftsm_fast.campaign",
     "Each folder of the runtime imports only the layers below it"),
    ("src/ftsm_fast/core/gains.py", "import ftsm_fast.sim.closed_loop",
     "Each folder of the runtime imports only the layers below it"),
    ("src/ftsm_fast/embed/mujoco_sim.py", "import ftsm_fast.testing.engines",
     "Each folder of the runtime imports only the layers below it"),
    ("src/ftsm_fast/embed/fmu.py", "import ftsm_fast.deploy.franka",
     "Each folder of the runtime imports only the layers below it"),
    ("generated/arm3/kernels.py", "import numpy",
     "Generated code imports only the standard library, Numba and its llvmlite"),
]


@pytest.mark.parametrize("path, line, contract", VIOLATIONS,
                         ids=[f"{v[0]}:{v[1]}" for v in VIOLATIONS])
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
