"""A non-editable install (`pip install .`) carries the generated kernels: they import and run
from site-packages, away from the repository."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

PROBE = textwrap.dedent("""
    import numpy as np, ftsm_fast, sys
    assert ftsm_fast.__file__.startswith(sys.argv[1]), ftsm_fast.__file__
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([0.3, -0.2, 0.0])
    for backend in ("numba", "casadi"):
        m = ftsm_fast.load_model("arm3", backend=backend)
        for name in ("mass_matrix", "mass_matrix_inv", "gravity", "M0", "Mprime"):
            assert np.all(np.isfinite(getattr(m, name)(q))), name
        for name in ("coriolis", "bias", "f"):
            assert np.all(np.isfinite(getattr(m, name)(q, qd))), name
        assert np.all(np.isfinite(m.forward_dynamics(q, qd, np.ones(3))))
        assert m.step_kernel is not None
    print("ok")
""")


def test_non_editable_install_loads_and_runs_every_kernel(tmp_path):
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
