"""The Numba step kernels as C-callable function pointers (``numba.cfunc``).

For a braked step of a model with m joints, n active, P parameters and G gains the C signature is

    void step(double t, const double *q /*m*/, const double *qd /*m*/, const double *obs /*2n*/,
              const double *q_ref /*n*/, const double *qd_ref /*n*/, const double *qdd_ref /*n*/,
              const double *e0 /*n*/, const double *gains /*G*/, const double *params /*P*/,
              double dt, double *u /*n*/, double *obs_next /*2n*/, double *diag /*5n*/,
              int64_t *fault /*1*/);

(``step_free``: obs is [ĥ1] (1), the references have m entries, diag 3m, obs_next 1.) The sizes
are in ``manifest.json["kernels"][name]``; the function allocates nothing and never raises: a
fault code is written instead. The address (``.address``) stays valid while the returned object
lives; give it to any C caller (ctypes, cffi, a simulator's plugin loader).
"""

from __future__ import annotations

from numba import carray, cfunc, types

from ftsm_fast.loader import load_model

_PTR = types.CPointer(types.float64)


def step_cfunc(model: str = "arm3", kernel: str = "step"):
    """Compile kernel ``kernel`` of ``model`` as a C function; returns the ``numba.cfunc``."""
    mdl = load_model(model)
    info = mdl.manifest["kernels"][kernel]
    fn = getattr(mdl.kernels, kernel)
    ins, outs = info["inputs"], info["outputs"]
    # braked steps carry the observer state obs/obs_next, the free step ĥ1 as h1_hat/h1_next
    nobs, nobs_next = ins.get("obs", ins.get("h1_hat")), outs.get("obs_next", outs.get("h1_next"))
    nq, nr, ng, npar = ins["q"], ins["q_ref"], ins["gains"], ins["params"]
    nu, ndiag = outs["u"], outs["diag"]
    sig = types.void(types.float64, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR,
                     types.float64, _PTR, _PTR, _PTR, types.CPointer(types.int64))

    @cfunc(sig, nopython=True, error_model="numpy")
    def c_step(t, q, qd, obs, q_ref, qd_ref, qdd_ref, e0, gains, params, dt, u, obs_next, diag,
               fault):
        fn(t, carray(q, nq), carray(qd, nq), carray(obs, nobs), carray(q_ref, nr),
           carray(qd_ref, nr), carray(qdd_ref, nr), carray(e0, nr), carray(gains, ng),
           carray(params, npar), dt, carray(u, nu), carray(obs_next, nobs_next),
           carray(diag, ndiag), carray(fault, 1))

    return c_step
