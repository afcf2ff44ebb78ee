"""The Numba step as a C function pointer, called through ctypes by code that knows no Numba."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.embed.cabi import step_cfunc
from tests.helpers.step_reference import random_step_inputs
from tests.helpers.steps import STEP_INPUTS, run_numba_step

D = ctypes.POINTER(ctypes.c_double)
SIGNATURE = ctypes.CFUNCTYPE(None, ctypes.c_double, D, D, D, D, D, D, D, D, D, ctypes.c_double,
                             D, D, D, ctypes.POINTER(ctypes.c_int64))


def c_array(values):
    values = np.atleast_1d(np.asarray(values, dtype=float))
    return (ctypes.c_double * len(values))(*values)


@pytest.fixture(scope="module")
def c_step():
    compiled = step_cfunc("arm3", "step")
    return compiled, SIGNATURE(compiled.address)


@pytest.mark.parametrize("bad", [False, True])
def test_cfunc_step_through_ctypes_equals_python_step(c_step, rng, bad):
    _, fn = c_step
    model = load_model("arm3")
    for _ in range(10):
        x = random_step_inputs(rng, model, mode=1.0, eta_p=0.7)
        if bad:
            x["q"] = x["q"].copy()
            x["q"][1] = np.nan
        ref = run_numba_step(model, x)
        args = [x[k] if k in ("t", "dt") else c_array(x[k]) for k in STEP_INPUTS]
        # a C caller sizes its buffers from the manifest (or <model>_model.h): the pointers
        # carry no length
        size = {a["name"]: a["size"] for a in model.arguments("step")}
        u, state_next, diag = (ctypes.c_double * size["u"])(), \
            (ctypes.c_double * size["state_next"])(), (ctypes.c_double * size["diag"])()
        fault = (ctypes.c_int64 * 1)()
        fn(*args, u, state_next, diag, fault)
        assert fault[0] == ref["fault"] == (1 if bad else 0)
        assert np.array_equal(np.array(u[:]), ref["u"])
        assert np.array_equal(np.array(state_next[:]), ref["state_next"])
        assert np.array_equal(np.array(diag[:]), ref["diag"])
