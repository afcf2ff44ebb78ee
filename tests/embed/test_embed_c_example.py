"""examples/c closes scenario A1 (arm3) and scenario track (the UR5, through the same source and
the UR5's generated header) in plain C (generated step + generated forward dynamics + RK4) and
agrees with the Python simulator to 1e-9."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from ftsm_fast.sim.experiments import run_scenario

REPO = Path(__file__).resolve().parents[2]
GEN = REPO / "generated" / "arm3" / "c"


@pytest.mark.parametrize("model, scenario", [
    ("arm3", "A1"), pytest.param("ur5", "track", marks=pytest.mark.slow)])
def test_c_closed_loop_matches_python_simulator(tmp_path, model, scenario):
    exe, gen = tmp_path / "closed_loop", REPO / "generated" / model / "c"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", f"-I{gen}", f"-DMODEL={model}",
                    f"-DMODEL_UP={model.upper()}", f"-DSCENARIO={scenario.upper()}",
                    str(REPO / "examples" / "c" / "closed_loop.c"), str(gen / f"{model}.c"),
                    "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe), "1.0"], capture_output=True, text=True, check=True)
    assert "median" in proc.stderr and "ns" in proc.stderr  # per-step time in C
    rows = np.loadtxt(proc.stdout.splitlines(), delimiter=",", skiprows=1)
    run = run_scenario(scenario, duration=1.0, model=model, controller="step")  # the C's law
    m, n = run.model.m, run.model.n
    assert rows.shape == (len(run.traj.t), 1 + 2 * m + n)
    assert np.max(np.abs(rows[:, 0] - run.traj.t)) < 1e-12
    assert np.max(np.abs(rows[:, 1:1 + m] - run.traj.q)) < 1e-9
    assert np.max(np.abs(rows[:, 1 + m:1 + 2 * m] - run.traj.qd)) < 1e-9
    u_scale = np.max(np.abs(run.traj.u))
    assert np.max(np.abs(rows[:, 1 + 2 * m:] - run.traj.u)) < 1e-9 * u_scale


def _build(tmp_path, *extra) -> Path:
    exe = tmp_path / "closed_loop_checked"
    subprocess.run(["gcc", "-std=c99", "-O1", "-g", "-Wall", "-Werror", *extra, f"-I{GEN}",
                    str(REPO / "examples" / "c" / "closed_loop.c"), str(GEN / "arm3.c"), "-lm",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def plain_exe(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("c"))


@pytest.mark.parametrize("arg", ["1e12", "-1", "0", "nan", "inf", "abc", "1x", "1e-9"])
def test_c_example_refuses_a_bad_duration_before_any_work(plain_exe, arg):
    proc = subprocess.run([str(plain_exe), arg], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "error: duration_s" in proc.stderr


@pytest.mark.slow
def test_c_example_runs_clean_under_address_leak_and_undefined_behaviour_sanitizers(tmp_path):
    exe = _build(tmp_path, "-fsanitize=address,undefined", "-fno-sanitize-recover=all")
    env = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([str(exe), "0.05"], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr
    assert len(proc.stdout.splitlines()) == 1 + 500


def test_c_and_python_round_a_half_sample_duration_alike(plain_exe):
    from ftsm_fast.core.scenarios import run_settings, sample_count

    assert sample_count(0.00005, 10_000.0) == 1 and run_settings(duration=0.00005)
    proc = subprocess.run([str(plain_exe), "0.00005"], capture_output=True, text=True)
    assert proc.returncode == 0 and len(proc.stdout.splitlines()) == 1 + 1


TWO_JOINTS = """<?xml version="1.0"?>
<robot name="duo">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.2 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.2 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/></joint>
</robot>
"""


@pytest.mark.slow
def test_make_takes_any_model_folder(tmp_path):
    """A model built into ./models was refused ("No rule to make target
    ../../generated/duo/c/duo.c"): MODEL may be a model folder, and so may MODEL_DIR; a folder
    without the model's C is one clear line."""
    import shutil

    from codegen.build import build

    (tmp_path / "duo.urdf").write_text(TWO_JOINTS)
    build(tmp_path / "duo.urdf", tmp_path / "models")
    example = tmp_path / "example"
    example.mkdir()
    for name in ("Makefile", "closed_loop.c"):
        shutil.copy(REPO / "examples" / "c" / name, example / name)
    folder = tmp_path / "models" / "duo"
    run = run_scenario("track", duration=0.2, model=folder, controller="step")
    for how in ([f"MODEL={folder}"], [f"MODEL_DIR={folder}/"], ["MODEL=../models/duo"]):
        made = subprocess.run(["make", "-B", *how], cwd=example, capture_output=True, text=True)
        assert made.returncode == 0, made.stderr
        out = subprocess.run(["./closed_loop", "0.2"], cwd=example, capture_output=True,
                             text=True, check=True).stdout
        rows = np.loadtxt(out.splitlines(), delimiter=",", skiprows=1)
        assert np.max(np.abs(rows[:, 1:3] - run.traj.q)) < 1e-9
    missing = subprocess.run(["make", "MODEL=../models/none"], cwd=example, capture_output=True,
                             text=True)
    assert missing.returncode == 2
    assert "no generated C for model 'none' in ../models/none/c" in missing.stderr
