"""`python -m codegen build`: deterministic, stale output detected, every model packaged, printers
faithful to the expressions they print, any m builds."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from codegen.build import GENERATED, build, check
from codegen.emit.numba_backend import expression

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_committed_generated_is_not_stale():
    proc = subprocess.run([sys.executable, "-m", "codegen", "build", "--check"], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_build_is_byte_identical_on_rerun(tmp_path):
    build("arm3", tmp_path / "a")
    build("arm3", tmp_path / "b")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*")
                   if p.is_file())
    assert len(files) > 10
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


@pytest.mark.slow
def test_check_names_stale_missing_and_extra_files(tmp_path):
    build("arm3", tmp_path)
    assert check("arm3", tmp_path) == []
    with open(tmp_path / "arm3" / "kernels.py", "a") as fh:
        fh.write("# edited\n")
    (tmp_path / "arm3" / "step.casadi").unlink()
    (tmp_path / "arm3" / "left_over.casadi").write_text("x")
    stale = check("arm3", tmp_path)
    name = tmp_path.name
    assert stale == sorted([f"{name}/arm3/kernels.py", f"{name}/arm3/left_over.casadi",
                            f"{name}/arm3/step.casadi"])


def test_check_detects_a_changed_model_file(tmp_path):
    src = (REPO / "src/ftsm_fast/robots/arm3.toml").read_text()
    model = tmp_path / "arm3.toml"
    model.write_text(src)
    build(model, tmp_path / "gen")
    model.write_text(src.replace("m_l = 10.0", "m_l = 11.0", 1))
    stale = check(model, tmp_path / "gen")
    assert "gen/arm3/manifest.json" in stale  # input hash and parameter values changed


def test_every_generated_model_is_packaged():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    for manifest in (REPO / "generated").glob("*/manifest.json"):
        name = manifest.parent.name
        assert f"ftsm_fast.generated.{name}" in cfg["packages"]
        assert f"ftsm_fast.generated.{name}.c" in cfg["packages"]


def test_every_python_package_of_the_source_is_packaged():
    """A subpackage missing from the list would be missing from a wheel (setuptools lists
    packages, it does not find them)."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    for root, prefix in ((REPO / "src" / "ftsm_fast", "ftsm_fast"), (REPO / "codegen", "codegen")):
        for init in root.rglob("__init__.py"):
            parts = init.parent.relative_to(root).parts
            assert ".".join((prefix, *parts)) in cfg["packages"], init


TRICKY = ["x/y**2", "x/(x + y)**2", "(x + y)**(-3)", "-x**2", "x**y", "x**(-y)",
          "Abs(x)**Rational(5, 3)*sign(x)", "sqrt(x + 2)/y**4", "x*(y**2 + 1)**(-1/2)", "2**x/y**3",
          "exp(-y*x)/(1 + x**2)**2", "1/(x*y)**3"]


@pytest.mark.parametrize("text", TRICKY)
def test_numba_printer_preserves_value(text):
    x, y = sp.symbols("x y", real=True)
    expr = sp.sympify(text, locals={"x": x, "y": y})
    code = expression(expr, {})
    for xv, yv in [(0.7, 1.3), (2.1, -0.4), (1.5, 0.9)]:
        want = float(expr.subs({x: xv, y: yv}).evalf(30))
        got = eval(code, {"math": math, "abs": abs,
                          "_sign": lambda v: float(np.sign(v))}, {"x": xv, "y": yv})
        assert got == pytest.approx(want, rel=1e-13), code


@pytest.mark.parametrize("m, passive", [(2, ()), pytest.param(4, (3,), marks=pytest.mark.slow),
                                       pytest.param(4, (1,), marks=pytest.mark.slow)])
def test_other_arms_build_and_match_their_symbolic_model(tmp_path, m, passive):
    from codegen.model import derive
    from ftsm_fast.describe.spec import uniform_spec

    spec = uniform_spec(m, passive=passive, name=f"arm{m}p{''.join(map(str, passive))}")
    path = tmp_path / f"{spec.name}.toml"
    links = "".join("[[link]]\na = 1.0\nl = 0.5\nm_l = 10.0\nI_l = 1.0\nm_m = 1.0\nI_m = 1.0\n"
                    "k_r = 2.0\n" for _ in range(m))
    lists = f"passive = {[i + 1 for i in passive]}\nbrake = {[i + 1 for i in passive]}\n"
    path.write_text(f'name = "{spec.name}"\ng0 = 9.81\nf_s = 0.0\nf_d = 0.0\n{lists}{links}')
    build(path, tmp_path / "gen")
    from ftsm_fast import load_model
    from ftsm_fast.core.gains import gain_vector
    from ftsm_fast.describe.descriptions import load_spec

    model = load_model(tmp_path / "gen" / spec.name)
    sym = derive(load_spec(path))
    params = np.array(sym.spec.param_values)
    rng = np.random.default_rng(m)
    fB = sp.lambdify(list(sym.q), sym.B.subs(dict(zip(sym.params, params, strict=True))))
    for _ in range(5):
        q = rng.uniform(-3, 3, m)
        B = np.array(fB(*q), dtype=float)
        assert np.allclose(model.mass_matrix_inv(q) @ B, np.eye(m), atol=1e-12)
        u, state, diag, fault = model.output_buffers("step")
        n = model.n
        model.kernels.step(0.1, q, np.zeros(m), np.zeros(2 * n), np.zeros(n), np.zeros(n),
                           np.zeros(n), np.zeros(n), gain_vector(model, "step"), params, 1e-3,
                           u, state, diag, fault)
        assert fault[0] == 0 and np.all(np.isfinite(u))


def test_manifest_arguments_are_the_kernels_signatures():
    import inspect

    from ftsm_fast import load_model

    model = load_model("arm3")
    for name, info in model.manifest["kernels"].items():
        params = list(inspect.signature(getattr(model.kernels, name).py_func).parameters)
        assert [a["name"] for a in info["arguments"]] == params, name
    assert [a["name"] for a in model.arguments("step")][-4:] == ["u", "state_next", "diag", "fault"]


def _modified_arm3(tmp_path, m_l1: float) -> Path:
    path = tmp_path / "arm3.toml"
    text = (REPO / "src/ftsm_fast/robots/arm3.toml").read_text()
    path.write_text(text.replace("m_l = 10.0", f"m_l = {m_l1!r}", 1))
    return path


@pytest.mark.slow
def test_a_build_killed_at_any_moment_leaves_a_loadable_model(tmp_path):
    import os
    import signal
    import time

    from ftsm_fast import load_model

    root = tmp_path / "gen"
    build(_modified_arm3(tmp_path, 11.0), root)
    seen = set()
    for delay in (0.3, 0.6, 0.9, 1.2, 1.5):
        _modified_arm3(tmp_path, 12.0 + delay)
        proc = subprocess.Popen([sys.executable, "-m", "codegen", "build", "--model",
                                 str(tmp_path / "arm3.toml"), "--out", str(root)], cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        model = load_model(root / "arm3")  # verified against its manifest, or refused
        assert model.M0(np.zeros(3)).shape == (2, 2)
        seen.add(model.params[model.param_names.index("m_l1")])
    assert len(seen) >= 1


@pytest.mark.parametrize("damage", ["truncate", "edit", "delete"])
def test_loader_refuses_a_model_whose_files_do_not_match_its_manifest(tmp_path, damage):
    from ftsm_fast import load_model
    from ftsm_fast.core.manifest import ModelError

    build("arm3", tmp_path)
    folder = tmp_path / "arm3"
    load_model(folder)  # verified once: a file damaged since is verified again, not trusted
    target = folder / ("kernels.py" if damage != "delete" else "step.casadi")
    if damage == "truncate":
        target.write_bytes(b"")
    elif damage == "edit":
        target.write_text(target.read_text().replace("FAULT_BAD_SIZE = 4", "FAULT_BAD_SIZE = 5"))
    else:
        target.unlink()
    with pytest.raises(ModelError, match=f"{target.name} missing or not matching the manifest"):
        load_model(folder)


def test_a_model_folder_built_with_out_loads_with_both_backends(tmp_path):
    from ftsm_fast import load_model

    build(_modified_arm3(tmp_path, 13.0), tmp_path / "gen")
    ref = load_model("arm3", params={"m_l1": 13.0})
    for backend in ("numba", "casadi"):
        model = load_model(tmp_path / "gen" / "arm3", backend=backend)
        assert np.allclose(model.mass_matrix([0.1, 0.2, 0.3]), ref.mass_matrix([0.1, 0.2, 0.3]),
                           rtol=1e-14)


def test_a_model_built_with_out_loads_with_numba_in_later_processes_from_its_cache(tmp_path):
    """Numba records the kernel module's name in its cache; a second process loading the same
    folder must find that module (it is registered before its code runs), not fail on import."""
    build("arm3", tmp_path)
    code = ("import numpy as np; from ftsm_fast import load_model; "
            f"m = load_model({str(tmp_path / 'arm3')!r}); "
            "print(m.forward_dynamics(np.zeros(3), np.zeros(3), np.ones(3)).tolist())")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=tmp_path) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), runs[-1].stderr[-2000:]
    assert runs[0].stdout == runs[1].stdout
    assert any(p.suffix == ".nbi" for p in (tmp_path / "arm3" / "__pycache__").iterdir())


def test_a_description_never_silently_replaces_another_model(tmp_path):
    from ftsm_fast.core.validation import SpecError

    with pytest.raises(SpecError, match="name of a built-in model.*--replace"):
        build(_modified_arm3(tmp_path, 11.0), GENERATED)  # refused before writing
    other = tmp_path / "other"
    other.mkdir()
    build(_modified_arm3(tmp_path, 11.0), tmp_path / "gen")
    (other / "arm3.toml").write_text((tmp_path / "arm3.toml").read_text())
    with pytest.raises(SpecError, match="built from .* would replace it: pass --replace"):
        build(other / "arm3.toml", tmp_path / "gen")
    build(other / "arm3.toml", tmp_path / "gen", replace=True)


def test_a_users_description_builds_into_models_of_the_working_folder(tmp_path, monkeypatch):
    """Without --out, a description given by path never lands in generated/ (or an installed
    package): it goes to ./models, and the summary says where."""
    path = _modified_arm3(tmp_path, 12.0)
    text = path.read_text().replace('name = "arm3"', 'name = "arm3_heavy"')
    path.write_text(text)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = sorted(p.name for p in GENERATED.iterdir())
    summary = build(path)
    assert f"into {work / 'models' / 'arm3_heavy'}" in summary
    assert (work / "models" / "arm3_heavy" / "manifest.json").is_file()
    assert sorted(p.name for p in GENERATED.iterdir()) == before


def test_check_names_the_folder_it_checked(tmp_path):
    build("arm3", tmp_path / "x")
    proc = subprocess.run([sys.executable, "-m", "codegen", "build", "--check", "--out",
                           str(tmp_path / "x")], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"{tmp_path / 'x'}/ is up to date"


@pytest.fixture
def built_copy(tmp_path):
    build("arm3", tmp_path)
    return tmp_path / "arm3"


def test_a_kernel_edited_after_loading_is_refused_when_first_used(built_copy):
    from ftsm_fast import load_model
    from ftsm_fast.core.manifest import ModelError

    model = load_model(built_copy)
    path = built_copy / "kernels.py"
    path.write_text(path.read_text().replace("FAULT_OK = 0", "FAULT_OK = 0  # edited"))
    with pytest.raises(ModelError, match="kernels.py missing or not matching"):
        model.mass_matrix(np.zeros(3))  # the kernels are read (and checked) on first use
    with pytest.raises(ModelError, match="kernels.py missing or not matching"):
        load_model(built_copy)  # and every load checks again


def test_a_package_beside_kernels_py_cannot_shadow_the_verified_file(built_copy):
    from ftsm_fast import load_model

    (built_copy / "kernels").mkdir()
    (built_copy / "kernels" / "__init__.py").write_text("raise SystemExit('shadow ran')\n")
    assert load_model(built_copy).mass_matrix(np.zeros(3)).shape == (3, 3)


@pytest.mark.parametrize("entry, match", [
    (None, "lists no kernels.py"),
    ("../../../etc/passwd", "is not a path inside the model folder"),
    ("/dev/zero", "is not a path inside the model folder"),
    ("c", "not a regular file"),
])
def test_a_manifest_must_list_the_loaded_files_and_only_files_inside_the_folder(built_copy, entry,
                                                                               match):
    import json

    from ftsm_fast import load_model
    from ftsm_fast.core.manifest import ModelError

    path = built_copy / "manifest.json"
    manifest = json.loads(path.read_text())
    if entry is None:
        del manifest["files"]["kernels.py"]
    else:
        manifest["files"][entry] = "0" * 64
    path.write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match=match):
        load_model(built_copy)


@pytest.mark.slow
def test_check_right_after_a_build_checks_what_the_build_wrote_relative_to_the_working_folder(
        tmp_path):
    """`build --model desc/x.toml --check` from another folder once compared against
    generated/ (exit 1, "stale") and read the relative path from the repository ("cannot
    read"). Paths are relative to the working folder, and --check checks the root the same
    build writes (./models here)."""
    (tmp_path / "desc").mkdir()
    text = (REPO / "src/ftsm_fast/robots/arm3.toml").read_text()
    (tmp_path / "desc" / "light.toml").write_text(text.replace('name = "arm3"',
                                                               'name = "arm3_light"'))
    cmd = [sys.executable, "-m", "codegen", "build", "--model", "desc/light.toml"]
    built = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    assert (tmp_path / "models" / "arm3_light" / "manifest.json").is_file()
    checked = subprocess.run([*cmd, "--check"], cwd=tmp_path, capture_output=True, text=True)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert checked.stdout.strip() == "models/ is up to date"
    (tmp_path / "desc" / "light.toml").write_text(
        text.replace('name = "arm3"', 'name = "arm3_light"').replace("m_l = 10.0", "m_l = 9.0"))
    stale = subprocess.run([*cmd, "--check"], cwd=tmp_path, capture_output=True, text=True)
    assert stale.returncode == 1 and "models/arm3_light/manifest.json" in stale.stdout


def test_a_build_runs_only_the_generator_the_describe_wing_and_the_cores_readers(tmp_path):
    """What a build imports of ftsm_fast: the describe wing and the core (its readers, and the
    loader the package's __init__ exports); never a layer of the runtime (sim, embed, deploy,
    identify, ...), so editing those leaves generated/ current; and every codegen module it
    imports is in the generator's hash (all but the command line)."""
    code = ("import sys; from codegen.build import build; "
            f"build('arm3', {str(tmp_path)!r}); "
            "print(sorted(m for m in sys.modules if m.startswith(('codegen', 'ftsm_fast'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    imported = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert "codegen.regressor" in imported and "ftsm_fast.describe.urdf" in imported
    layers = {m.split(".")[1] for m in imported if m.startswith("ftsm_fast.")}
    assert layers <= {"core", "describe"}, layers
    assert "codegen.__main__" not in imported


def test_a_build_says_each_stage_on_stderr_with_a_rough_total_first(tmp_path, capsys):
    from codegen.__main__ import main as codegen_main

    assert codegen_main(["build", "--model", "arm3", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("build arm3: 3 joints: roughly ") and err[0].endswith(
        "s (derive, simplify, emit)")
    stages = [line.split(": ", 1)[1].split(" (at ")[0] for line in err[1:]]
    assert stages == ["deriving the dynamics (SymPy)",
                      "deriving the regressor and its base parameters",
                      "simplifying the kernels (common subexpressions)",
                      "emitting Numba, CasADi and C", "checking the mass matrix"]
