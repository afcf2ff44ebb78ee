"""A non-editable install (`pip install .`) carries the generated kernels: they import and run
from site-packages, away from the repository."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: a fresh virtual environment or install of its own (a minute): docs/getting_started.md
pytestmark = pytest.mark.packaging

REPO = Path(__file__).resolve().parents[2]

PROBE = textwrap.dedent("""
    import numpy as np, ftsm_fast, sys
    import ftsm_fast.campaign, ftsm_fast.tuning.space  # the subpackages are installed too
    from ftsm_fast.core.gains import gain_vector, named_gains
    from ftsm_fast.testing.numpy_reference import law44_step
    assert ftsm_fast.__file__.startswith(sys.argv[1]), ftsm_fast.__file__
    assert ftsm_fast.campaign.__file__.startswith(sys.argv[1]), ftsm_fast.campaign.__file__
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([0.3, -0.2, 0.0])

    def close(a, b, tol=1e-9):
        a, b = np.asarray(a, float), np.asarray(b, float)
        return a.shape == b.shape and np.max(np.abs(a - b)) <= tol * max(np.max(np.abs(b)), 1)

    for backend in ("numba", "casadi"):
        m = ftsm_fast.load_model("arm3", backend=backend)
        B, Binv, bias = m.mass_matrix(q), m.mass_matrix_inv(q), m.bias(q, qd)
        a = list(m.active)
        # each kernel against an identity of the others (values, not only finiteness)
        assert close(B @ Binv, np.eye(3)), (backend, "mass_matrix_inv")
        assert close(bias, m.coriolis(q, qd) @ qd + m.gravity(q)), (backend, "bias")
        assert close(m.f(q, qd), np.linalg.solve(B, -bias)), (backend, "f")
        assert close(m.forward_dynamics(q, qd, np.ones(3)), np.linalg.solve(B, 1 - bias))
        assert close(m.M0(q), Binv[np.ix_(a, a)]), (backend, "M0")
        assert m.Mprime(q).shape == (3, 2) and np.all(np.isfinite(m.Mprime(q)))
        # the step: observer + law 44 against the NumPy reference on the same B and n
        x = dict(t=0.3, q=q, qd=qd, state=np.array([0.2, -0.1, 0.05, 0.0]),
                 q_ref=np.array([0.05, 0.1]), qd_ref=np.array([0.2, -0.3]),
                 qdd_ref=np.array([1.0, -2.0]), e0=np.array([0.05, 0.1]),
                 gains=gain_vector(m, "step"), params=m.params.copy(), dt=1e-4)
        want = law44_step(Binv, bias, a, x, named_gains(m, "step"))
        if backend == "numba":
            u, state_next, diag, fault = m.output_buffers("step")
            m.kernels.step(*x.values(), u, state_next, diag, fault)
        else:
            res = m.kernel("step").call(x)
            u, state_next, fault = (np.array(res[k], float).ravel()
                                    for k in ("u", "state_next", "fault"))
        assert int(fault[0]) == 0, (backend, fault)
        assert close(u, want["u"]) and close(state_next, want["state_next"]), backend
    print("ok")
""")


def test_non_editable_install_runs_every_kernel_and_the_step_agrees_with_numpy(tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--no-compile", "-q", "--target", str(target), str(REPO)],
                   check=True, capture_output=True, text=True)
    assert (target / "ftsm_fast" / "generated" / "arm3" / "c" / "arm3.c").is_file()
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", PROBE, str(target)], cwd=tmp_path, env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_read_only_install_without_a_writable_home_falls_back_to_a_temporary_cache(tmp_path):
    """Numba refuses to compile a cache=True function it cannot cache anywhere; the package then
    points it at a temporary folder with a warning instead of failing."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--no-compile", "-q", "--target", str(target), str(REPO)],
                   check=True, capture_output=True, text=True)
    # every package folder unusable for caches, whoever runs this (root ignores permissions):
    # a *file* named __pycache__ can hold no cache
    for folder in [target / "ftsm_fast", *(target / "ftsm_fast").rglob("*")]:
        if folder.is_dir() and folder.name != "__pycache__":
            cache = folder / "__pycache__"
            if cache.is_dir():
                subprocess.run(["rm", "-rf", str(cache)], check=True)
            cache.write_text("not a folder")
    (tmp_path / "no_cache").write_text("a file, so no cache folder can be made below it")
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path / "nohome"),
           "XDG_CACHE_HOME": str(tmp_path / "no_cache" / "x")}
    out = subprocess.run([sys.executable, "-W", "always", "-c", PROBE, str(target)],
                         cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "ok"
    assert "Numba cannot write its cache" in out.stderr and "for this process only" in out.stderr
