"""``Model.py_call``: the generated C step as a CPython extension bound to packed buffers computes
bit for bit what the Numba step computes (faults included), checks its buffers once when it is
made, takes no argument per call, allocates nothing per call and never raises."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.core.registry import UnknownController
from tests.helpers.step_reference import random_step_inputs
from tests.helpers.steps import STEP_INPUTS, run_numba_step


@pytest.fixture(scope="module", params=["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def bound(request):
    model = load_model(request.param)
    return model, model.py_call("step")


def _write(model, step, x: dict) -> None:
    for key in STEP_INPUTS:
        if key == "params":
            step.lumped[:] = model.lump(x[key])
        else:
            getattr(step, key)[:] = x[key]


@pytest.mark.parametrize("bad", [None, "nan_q", "bad_gain"])
def test_py_call_equals_the_numba_step_bit_for_bit(bound, bad):
    model, step = bound
    rng = np.random.default_rng(31)
    for _ in range(30):
        x = random_step_inputs(rng, model, mode=1.0, eta_p=0.7)
        if bad == "nan_q":
            x["q"] = x["q"].copy()
            x["q"][0] = np.nan
        elif bad == "bad_gain":
            x["gains"] = x["gains"].copy()
            x["gains"][0] = -1.0  # eps0 > 0 is required: fault 5
        ref = run_numba_step(model, x, lumped=True)
        _write(model, step, x)
        assert step.run() is None
        assert step.fault[0] == ref["fault"] == {None: 0, "nan_q": 1, "bad_gain": 5}[bad]
        for key in ("u", "state_next", "diag"):
            assert np.array_equal(getattr(step, key), ref[key]), key


def test_py_call_allocates_nothing_per_call(bound):
    _, step = bound
    run = step.run
    run()
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for _ in range(10_000):
        run()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = [s for s in after.compare_to(before, "filename") if s.size_diff > 0
             and "tracemalloc" not in str(s.traceback)]
    assert sum(s.size_diff for s in grown) < 1024, grown[:3]


def test_the_buffers_are_the_extensions_own_and_sized_once():
    """No caller buffer can be too short: the extension owns its memory, sized from the kernel's
    sparsity and checked against the manifest when the step is made; NumPy views of it keep it
    alive and cannot be resized away from it."""
    model = load_model("arm3")
    step = model.py_call("step")
    sizes = {a["name"]: a["size"] for a in model.arguments("step")}
    assert step.q.shape == (sizes["q"],) and step.diag.shape == (sizes["diag"],)
    assert len(step.inputs) == step.run.n_inputs and len(step.outputs) == step.run.n_outputs
    assert np.shares_memory(step.inputs, np.frombuffer(step.run, dtype=np.float64))
    with pytest.raises(ValueError):
        step.inputs.resize(3, refcheck=False)  # owns no data
    u = step.u
    del step  # the views keep the extension's memory alive
    u[:] = 1.0
    again = model.py_call("step")
    with pytest.raises(TypeError, match="takes no arguments"):
        again.run(1.0)
    with pytest.raises(TypeError, match="takes no arguments"):  # the vectorcall path's check
        again.run(t=1.0)
    assert again.inputs.ctypes.data % 64 == 0  # on a cache line: no run's alignment is chance
    with pytest.raises(UnknownController, match="has no controller 'mass_matrix'"):
        model.py_call("mass_matrix")


def test_py_call_binds_the_lumped_twin_or_the_raw_step_and_nothing_else():
    model = load_model("arm3")
    lumped, raw = model.py_call("step"), model.py_call("step", lumped=False)
    assert np.array_equal(lumped.lumped, model.lumped) and not hasattr(lumped, "params")
    assert np.array_equal(raw.params, model.params) and not hasattr(raw, "lumped")
    with pytest.raises(TypeError, match="lumped must be True or False"):
        model.py_call("step", lumped="no")


def test_rebinding_a_buffer_view_is_refused_not_silently_ignored():
    """``step.q = q`` once rebound the name and left the compiled buffer as it was: run() then
    returned u for the old q with fault 0. It raises, spelling the assignment that works."""
    model = load_model("arm3")
    step = model.py_call("step")
    for name in ("q", "qd", "state", "q_ref", "gains", "lumped", "dt", "u", "fault", "inputs"):
        with pytest.raises(AttributeError, match=rf"step\.{name}\[:\] = value"):
            setattr(step, name, np.zeros(3))
    step.q[:] = [0.5, 0.0, 0.0]  # writing into the view reaches the compiled step
    assert step.inputs[1] == 0.5
