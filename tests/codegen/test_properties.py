"""Property-based (hypothesis) checks of two promises, on inputs no one picked by hand.

* The step kernels: whatever the values (NaN, ±inf, 1e300, subnormals in states, gains and
  parameters), a step never raises and never emits a non-finite number; it returns fault 1 exactly
  for a non-finite input, fault 5 exactly for a gain, parameter or dt the Python validation
  refuses, else 0, 2 or 3; on a fault u = 0 with the controller state held; Numba and CasADi
  agree to the bit.
* The public wrappers: whatever is passed (any shape, dtype, None, strings, wrong lengths), they
  return a result of the documented shape or raise ValueError / GainError naming the argument,
  and the raw kernels never write outside their buffers.

Examples are derandomized, so CI runs the same bounded set on every machine.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ftsm_fast import load_model
from ftsm_fast.core.gains import GainError, gain_vector
from ftsm_fast.core.parameters import validate_params
from ftsm_fast.core.validation import SpecError

PROPERTY = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 5e-324, -5e-324, 0.0, -0.0])


@pytest.fixture(scope="module")
def models():
    return load_model("arm3"), load_model("arm3", backend="casadi")


def values(size: int, low: float, high: float):
    """Arrays of mostly realistic values with an occasional special one."""
    return st.lists(st.one_of(st.floats(low, high), SPECIAL, st.floats(low, high),
                              st.floats(low, high)), min_size=size, max_size=size).map(np.array)


def inputs_of(model, kernel: str) -> list[dict]:
    return [a for a in model.arguments(kernel) if a["kind"] in ("in", "scalar")]


@st.composite
def step_inputs(draw, model, kernel: str):
    """Named inputs of a step kernel: states and references anywhere, gains and parameters
    around their nominal values, each with an occasional NaN, ±inf, 1e300 or subnormal."""
    x = {}
    for a in inputs_of(model, kernel):
        name, size = a["name"], a["size"]
        if name == "t":
            x[name] = draw(st.one_of(st.floats(0.0, 20.0), SPECIAL))
        elif name == "dt":
            x[name] = draw(st.one_of(st.sampled_from([1e-4, 1e-3]), SPECIAL))
        elif name in ("gains", "params"):  # inf·0 = NaN is one more special value here
            nominal = gain_vector(model, kernel) if name == "gains" else model.params
            with np.errstate(invalid="ignore"):
                x[name] = nominal * draw(values(size, 0.2, 5.0))
        else:
            x[name] = draw(values(size, -4.0, 4.0))
    return x


def admissible(model, kernel: str, x: dict) -> bool:
    """The Python-side validation (gain_vector, validate_params) of the gains, params, dt > 0
    and t >= 0 (the time since the run started, which the controller object keeps)."""
    entry = model.controllers[kernel]
    try:
        gain_vector(model, kernel, dict(zip(entry.gain_vector, x["gains"], strict=True)))
        validate_params(model.param_names, tuple(x["params"]),
                        dict(zip(model.param_names, x["params"], strict=True)))
    except (GainError, SpecError):
        return False
    return x["dt"] > 0 and x["t"] >= 0


def run_both(models, kernel, x):
    """(Numba outputs, CasADi outputs), each [u, state_next, diag, fault]."""
    nb, ca = models
    outs = [np.zeros(a["size"], dtype=np.int64 if a["kind"] == "fault" else np.float64)
            for a in nb.arguments(kernel) if a["kind"] in ("out", "fault")]
    ins = [x[a["name"]] for a in inputs_of(nb, kernel)]
    getattr(nb.kernels, kernel)(*ins, *outs)
    res = ca.kernel(kernel)(*ins)
    return outs, [np.array(r, dtype=float).ravel() for r in res]


@pytest.mark.parametrize("kernel", ["step", "step_implicit", "step_tanh", "law31",
                                    "baseline_ctc", "step_locked", "step_free"])
def test_a_step_never_emits_non_finite_values_and_reports_every_fault(models, kernel):
    nb = models[0]
    state_in = "state"

    @PROPERTY
    @given(x=step_inputs(nb, kernel))
    def check(x):
        (u, state_next, diag, fault), casadi = run_both(models, kernel, x)
        code = int(fault[0])
        assert code in (0, 1, 2, 3, 5)
        finite = all(np.all(np.isfinite(x[a["name"]])) for a in inputs_of(nb, kernel))
        assert (code == 1) == (not finite)
        if finite:  # fault 5 exactly when the runtime's own validation refuses a value
            assert (code == 5) == (not admissible(nb, kernel, x)), x
        for out in (u, state_next, diag):
            assert np.all(np.isfinite(out))
        if code:
            assert np.all(u == 0.0)
            held = np.where(np.isfinite(x[state_in]), x[state_in], 0.0)
            assert np.array_equal(state_next, held)
        assert code == int(casadi[3][0])
        for ours, theirs in zip((u, state_next, diag), casadi[:3], strict=True):
            assert np.array_equal(ours, theirs)

    check()


ANY_ARRAY = st.one_of(
    hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int64, np.int8, bool,
                                      np.complex128, np.uint16]),
               shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5)),
    st.none(), st.text(max_size=5), st.lists(st.floats(), max_size=5), st.integers())


@PROPERTY
@given(q=ANY_ARRAY, qd=ANY_ARRAY)
def test_numpy_wrappers_return_the_documented_shape_or_a_value_error(q, qd):
    arm = load_model("arm3")
    for call, shape in ((lambda: arm.mass_matrix(q), (3, 3)), (lambda: arm.bias(q, qd), (3,)),
                        (lambda: arm.M0(q), (2, 2))):
        try:
            out = call()
        except ValueError as exc:
            assert " q" in str(exc) or "qd" in str(exc) or str(exc).startswith(("q", "qd"))
            continue
        assert out.shape == shape and np.all(np.isfinite(out))


@PROPERTY
@given(lengths=st.lists(st.integers(0, 30), min_size=15, max_size=15))
def test_raw_step_never_touches_memory_outside_its_buffers(lengths):
    arm = load_model("arm3")
    args, guards = [], []
    for a, n in zip(arm.arguments("step"), lengths, strict=True):
        if a["kind"] == "scalar":
            args.append(0.1)
            continue
        dtype = np.int64 if a["kind"] == "fault" else np.float64
        buf = np.full(n + 4, 7, dtype=dtype)  # 4 guard entries after the view
        args.append(buf[:n])
        guards.append(buf[n:])
    arm.kernels.step(*args)
    assert all(np.all(g == 7) for g in guards)


GAIN_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10),
                        st.booleans(), st.none(), st.text(max_size=4),
                        st.sampled_from(["5/3", "1/2", "7/5", "3/0"]))


@PROPERTY
@given(kernel=st.sampled_from(["step", "step_sat", "law31", "baseline_smc", "step_free"]),
       data=st.data())
def test_gain_vector_returns_valid_gains_or_a_gain_error(kernel, data):
    arm = load_model("arm3")
    names = [g.name for g in arm.controllers[kernel].gains]
    picked = data.draw(st.dictionaries(st.sampled_from(names), GAIN_VALUES, max_size=3))
    try:
        g = gain_vector(arm, kernel, picked)
    except GainError:
        return
    assert g.shape == (len(arm.controllers[kernel].gain_vector),)
    assert np.all(np.isfinite(g))
