"""Numba, CasADi (Function and compiled C) agree to the bit (one walker fixes every operation's
order), and with direct SymPy/NumPy evaluation to 1e-12."""

from __future__ import annotations

import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ftsm_fast import load_model
from ftsm_fast.core.gains import gain_vector
from tests.helpers.randoms import random_params, random_state
from tests.helpers.step_reference import random_step_inputs, reference_step, symbolic_dynamics
from tests.helpers.steps import RTOL, STEP_INPUTS, close, run_casadi_step, run_numba_step

GEN = Path(__file__).resolve().parents[2] / "generated" / "arm3"


@pytest.fixture(scope="module")
def models():
    return load_model("arm3"), load_model("arm3", backend="casadi")


def test_dynamics_kernels_agree_with_sympy(arm3_symbolic, rng):
    syms = list(arm3_symbolic.q) + list(arm3_symbolic.qd) + list(arm3_symbolic.params)
    exprs = {"mass_matrix": arm3_symbolic.B, "coriolis": arm3_symbolic.C,
             "gravity": arm3_symbolic.g, "bias": arm3_symbolic.bias}
    fns = {k: sp.lambdify(syms, v, "numpy") for k, v in exprs.items()}
    for _ in range(5):
        p = random_params(rng, 3)
        nb, ca = load_model("arm3", params=p), load_model("arm3", backend="casadi", params=p)
        for _ in range(10):
            q, qd = random_state(rng, 3)
            ref = {k: np.array(fn(*q, *qd, *nb.params), dtype=float) for k, fn in fns.items()}
            Binv = np.linalg.inv(ref["mass_matrix"])
            ref["mass_matrix_inv"] = Binv
            ref["f"] = -Binv @ ref["bias"].ravel()
            u = rng.uniform(-50, 50, 3)
            ref["forward_dynamics"] = Binv @ (u - ref["bias"].ravel())
            qdd = rng.uniform(-20, 20, 3)
            ref["inverse_dynamics"] = ref["mass_matrix"] @ qdd + ref["bias"].ravel()
            ref["M0"] = Binv[:2, :2]
            ref["Mprime"] = Binv[:, :2]
            for model in (nb, ca):
                got = {"mass_matrix": model.mass_matrix(q), "coriolis": model.coriolis(q, qd),
                       "gravity": model.gravity(q), "bias": model.bias(q, qd),
                       "mass_matrix_inv": model.mass_matrix_inv(q), "f": model.f(q, qd),
                       "forward_dynamics": model.forward_dynamics(q, qd, u),
                       "M0": model.M0(q), "Mprime": model.Mprime(q),
                       # the arm has no friction in its description: τ = B q̈ + n
                       "inverse_dynamics": model.inverse_dynamics(q, qd, qdd)}
                for k, v in got.items():
                    # inverses lose a few digits to conditioning; 1e-12 relative on the rest
                    tol = RTOL * max(np.linalg.cond(ref["mass_matrix"]), 1) if k in (
                        "mass_matrix_inv", "f", "forward_dynamics", "M0", "Mprime") else RTOL
                    assert close(v, ref[k], tol), (model.backend, k)


@pytest.mark.parametrize("mode", [0.0, 1.0])
@pytest.mark.parametrize("eta_p", [1.0, 0.6])
def test_step_agrees_with_numpy_reference(models, arm3_symbolic, rng, mode, eta_p):
    nb, ca = models
    dyn = symbolic_dynamics(arm3_symbolic, nb.params)
    for _ in range(50):
        x = random_step_inputs(rng, nb, mode=mode, eta_p=eta_p)
        ref = reference_step(dyn, nb, x)
        a, b = run_numba_step(nb, x), run_casadi_step(ca, x)
        assert a["fault"] == 0 and b["fault"][0] == 0
        for key in ("u", "state_next", "diag"):
            assert close(a[key], ref[key], 1e-10), key  # vs dense-inverse NumPy
            assert np.array_equal(a[key], b[key]), key  # Numba vs CasADi: same operations


C_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include "arm3.h"
/* Reads the step's inputs (in order) as doubles from stdin, prints u, state_next, diag, fault. */
int main(void) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, i, k;
  double in[64], out[32];
  if (arm3_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  /* CasADi needs sz_arg/sz_res pointer slots, which may exceed n_in/n_out */
  const double **arg = malloc(sizeof(double *) * sz_arg);
  double **res = malloc(sizeof(double *) * sz_res);
  casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  double *w = malloc(sizeof(double) * (sz_w + 1));
  for (i = 0; i < 64 && scanf("%lf", &in[i]) == 1; i++) {}
  double *p = in;
  for (k = 0; k < arm3_step_n_in(); k++) { arg[k] = p; p += arm3_step_sparsity_in(k)[0]; }
  double *o = out;
  for (k = 0; k < arm3_step_n_out(); k++) { res[k] = o; o += arm3_step_sparsity_out(k)[0]; }
  if (arm3_step(arg, res, iw, w, 0)) return 2;
  for (i = 0; i < o - out; i++) printf("%.17g\n", out[i]);
  free(iw); free(w); free(arg); free(res);
  return 0;
}
"""


def test_generated_c_compiles_with_werror_and_matches_python(models, rng, tmp_path):
    nb, _ = models
    (tmp_path / "main.c").write_text(textwrap.dedent(C_MAIN))
    exe = tmp_path / "step_c"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", f"-I{GEN / 'c'}",
                    str(tmp_path / "main.c"), str(GEN / "c" / "arm3.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    for mode in (0.0, 1.0):
        x = random_step_inputs(rng, nb, mode=mode, eta_p=0.7)
        flat_in = np.concatenate([np.atleast_1d(np.asarray(x[k], float)) for k in STEP_INPUTS])
        out = subprocess.run([str(exe)], input="\n".join(repr(float(v)) for v in flat_in),
                             capture_output=True, text=True, check=True).stdout
        got = np.array([float(v) for v in out.split()])
        ref = run_numba_step(nb, x)
        want = np.concatenate([ref["u"], ref["state_next"], ref["diag"], [ref["fault"]]])
        assert got.shape == want.shape
        assert np.array_equal(got, want)  # %.17g round-trips: the C computes the same bits


def test_law31_kernel_agrees_between_backends(models, rng):
    nb, ca = models
    gains = gain_vector(nb, "law31", dict(eta="3/5", delta_dot_mode=1))
    for _ in range(20):
        x = random_step_inputs(rng, nb)
        x["gains"] = gains
        u, state, diag, fault = nb.output_buffers("law31")
        nb.kernels.law31(*[x[k] for k in STEP_INPUTS], u, state, diag, fault)
        assert fault[0] == 0
        res = ca.kernel("law31").call({k: x[k] for k in STEP_INPUTS})
        assert np.all(np.isfinite(u))
        assert np.array_equal(u, np.array(res["u"]).ravel())
        assert np.array_equal(diag, np.array(res["diag"]).ravel())


@pytest.mark.parametrize("kernel", ["step", "step_implicit", "law31", "step_locked"])
def test_backends_agree_in_sign_when_the_error_is_below_rounding(models, rng, kernel):
    """q = q_ref exactly and |e(0)| far below an ulp of q: s = (q − q_d) − e(0)e^(−φt) is a
    tiny number whose sign decides sign(σ); both backends form e = q − q_d first (as the law
    defines it) and round the same, so they command the same u."""
    nb, ca = models
    for _ in range(20):
        x = random_step_inputs(rng, nb)
        x["q"], x["qd"] = x["q"].copy(), x["qd"].copy()
        x["q"][list(nb.active)] = x["q_ref"]
        x["qd"][list(nb.active)] = x["qd_ref"]
        x["e0"] = rng.choice([-1, 1], 2) * 1e-17
        x["gains"] = gain_vector(nb, kernel)
        u, state, diag, fault = nb.output_buffers(kernel)
        getattr(nb.kernels, kernel)(*[x[k] for k in STEP_INPUTS], u, state, diag, fault)
        res = ca.kernel(kernel).call({k: x[k] for k in STEP_INPUTS})
        assert np.array_equal(u, np.array(res["u"]).ravel()), kernel
        assert np.array_equal(np.sign(diag[:2]), -np.sign(x["e0"]))  # s = −e(0)e^(−φt)


def test_a_builtin_model_named_by_its_folder_shares_its_numba_cache(tmp_path):
    """A built-in model loaded by name in one process and by its folder in another: Numba's cache
    of its kernels records the module's name, so both must give the kernels one name (they once
    did not: the second process failed with ModuleNotFoundError)."""
    import os
    import subprocess
    import sys

    from ftsm_fast import load_model

    folder = load_model("ur5").folder
    code = ("import sys, numpy as np, ftsm_fast\n"
            "m = ftsm_fast.load_model(sys.argv[1])\n"
            "print(repr(float(m.coriolis(np.full(6, 0.1), np.ones(6)).sum())))\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))  # a cold cache, filled by the first
    out = [subprocess.run([sys.executable, "-c", code, model], capture_output=True, text=True,
                          timeout=300, env=env) for model in (str(folder), "ur5")]
    assert [o.returncode for o in out] == [0, 0], out[1].stderr[-1500:]
    assert out[0].stdout == out[1].stdout
