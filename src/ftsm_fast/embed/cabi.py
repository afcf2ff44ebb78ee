"""The Numba step kernels as C-callable function pointers (``numba.cfunc``).

For a step kernel of a model with m joints, n active, P parameters and G gains the C signature is

    void step(double t, const double *q /*m*/, const double *qd /*m*/, const double *state /*S*/,
              const double *q_ref /*R*/, const double *qd_ref /*R*/, const double *qdd_ref /*R*/,
              const double *e0 /*R*/, const double *gains /*G*/, const double *params /*P*/,
              double dt, double *u /*n*/, double *state_next /*S*/, double *diag /*D*/,
              int64_t *fault /*1*/);

with S, R and D of the controller (braked laws: S = 2n, R = n; law 58: S = 1, R = m); every size
is in ``manifest.json["kernels"][name]["arguments"]`` and ``c/<model>_model.h``. A pointer carries
no length, so the caller must size its buffers from there. The function allocates nothing and
never raises: a fault code is written instead. The address (``.address``) stays valid while the
returned object lives; give it to any C caller (ctypes, cffi, a simulator's plugin loader).
"""

from __future__ import annotations

from numba import carray, cfunc, types

from ftsm_fast.core.loader import Model, as_model

_PTR = types.CPointer(types.float64)


def step_cfunc(model: Model | str = "arm3", controller: str = "step"):
    """Compile the step kernel of controller ``controller`` of ``model`` as a C function.

    Parameters
    ----------
    model : Model, str or path
        A built model (name or folder).
    controller : str
        A controller of the model's registry (``model.controllers``).

    Returns
    -------
    numba.core.ccallback.CFunc
        Its ``.address`` is the C function pointer (valid while the object lives); the buffers
        behind the pointers must have the sizes of ``load_model(model).arguments(controller)``.
    """
    mdl = as_model(model)
    mdl.controllers[controller]  # the registry's one error for an unknown one
    fn = getattr(mdl.kernels, controller)
    # every step kernel has the same argument kinds in the same order (t, q, qd, state, q_ref,
    # qd_ref, qdd_ref, e0, gains, params, dt, u, state_next, diag, fault); the sizes differ
    (nq, _, nobs, nr, _, _, _, ng, npar, _, nu, nobs_next, ndiag, _) = [
        a["size"] for a in mdl.arguments(controller)[1:]]
    sig = types.void(types.float64, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR, _PTR,
                     types.float64, _PTR, _PTR, _PTR, types.CPointer(types.int64))

    @cfunc(sig, nopython=True, error_model="numpy")
    def c_step(t, q, qd, state, q_ref, qd_ref, qdd_ref, e0, gains, params, dt, u, state_next, diag,
               fault):
        fn(t, carray(q, nq), carray(qd, nq), carray(state, nobs), carray(q_ref, nr),
           carray(qd_ref, nr), carray(qdd_ref, nr), carray(e0, nr), carray(gains, ng),
           carray(params, npar), dt, carray(u, nu), carray(state_next, nobs_next),
           carray(diag, ndiag), carray(fault, 1))

    return c_step
