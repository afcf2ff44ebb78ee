"""No public route reads or writes outside the buffers it is given.

Every generated Numba kernel checks the length of every array on entry (a step kernel reports
fault 4 and writes nothing else but u = 0 where u fits; any other kernel raises ValueError) and is
compiled for one signature, so another dtype, dimension or layout is a TypeError; the NumPy
wrappers and the checked CasADi functions refuse wrong shapes, dtypes and None by name.
"""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.core.registry import UnknownController
from tests.helpers.step_reference import random_step_inputs
from tests.helpers.steps import STEP_INPUTS

FAULT_BAD_SIZE = 4
SENTINEL = 12345.0


@pytest.fixture(scope="module")
def model():
    return load_model("arm3")


def buffers(model, kernel: str) -> list:
    """Correctly sized arguments of ``kernel`` (inputs finite, outputs zero)."""
    out = []
    for a in model.arguments(kernel):
        if a["kind"] == "scalar":
            out.append(0.1)
        elif a["kind"] == "fault":
            out.append(np.zeros(a["size"], dtype=np.int64))
        elif a["name"] == "params":
            out.append(model.params.copy())
        elif a["name"] == "lumped":
            out.append(model.lumped.copy())
        else:
            out.append(np.full(a["size"], 0.3))
    return out


def all_array_arguments(model):
    return [(k, i) for k in model.manifest["kernels"] for i, a in
            enumerate(model.arguments(k)) if a["kind"] != "scalar"]


@pytest.mark.slow  # (it compiles every kernel of the model: most of a minute, cold)
@pytest.mark.parametrize("delta", [-1, +1])
def test_every_kernel_refuses_every_array_of_the_wrong_length(model, delta):
    fn_of = model.kernels
    for kernel, i in all_array_arguments(model):
        args = buffers(model, kernel)
        a = model.arguments(kernel)[i]
        big = np.full(a["size"] + 8, SENTINEL, dtype=args[i].dtype)
        args[i] = big[: a["size"] + delta]  # a view into a larger buffer: overruns would show
        is_step = any(x["kind"] == "fault" for x in model.arguments(kernel))  # and its twin
        if is_step:
            getattr(fn_of, kernel)(*args)
            fault = args[-1]
            assert fault.size == 0 or fault[0] == FAULT_BAD_SIZE, (kernel, a["name"])
        else:
            with pytest.raises(ValueError, match=f"{kernel}: an argument has the wrong length"):
                getattr(fn_of, kernel)(*args)
        assert np.all(big[max(a["size"] + delta, 0):] == SENTINEL), (kernel, a["name"])
        if is_step:
            others = [x for j, x in enumerate(args) if j != i and isinstance(x, np.ndarray)
                      and model.arguments(kernel)[j]["kind"] == "out"
                      and model.arguments(kernel)[j]["name"] != "u"]
            assert all(np.all(x == 0.3) for x in others), kernel  # untouched


def test_step_with_short_diag_many_times_and_empty_outputs_never_crash(model):
    x = random_step_inputs(np.random.default_rng(1), model)
    step = model.kernels.step
    ins = [x[k] for k in STEP_INPUTS]
    for _ in range(200):
        fault = np.zeros(1, dtype=np.int64)
        step(*ins, np.zeros(2), np.zeros(4), np.zeros(5), fault)
        assert fault[0] == FAULT_BAD_SIZE
    empty = np.zeros(0)
    step(*ins, empty, empty, empty, np.zeros(0, dtype=np.int64))  # nothing to write: no-op
    buf = np.full(4, SENTINEL)
    fault = np.zeros(1, dtype=np.int64)
    step(*ins, buf[:1], *model.output_buffers("step")[1:3], fault)
    assert fault[0] == FAULT_BAD_SIZE and np.all(buf == SENTINEL)


def test_step_with_empty_q_reports_a_fault(model):
    x = random_step_inputs(np.random.default_rng(2), model)
    x["q"] = np.zeros(0)
    u, fault = np.full(2, 7.0), np.zeros(1, dtype=np.int64)
    model.kernels.step(*[x[k] for k in STEP_INPUTS], u, *model.output_buffers("step")[1:3],
                       fault)
    assert fault[0] == FAULT_BAD_SIZE and np.all(u == 0.0)


@pytest.mark.parametrize("which, bad", [
    ("u", np.zeros(2, dtype=np.int64)),
    ("fault", np.zeros(1, dtype=bool)),
    ("q", np.zeros((1, 3))),
    ("q", np.zeros(6)[::2]),
    ("q", np.zeros(3, dtype=np.float32)),
])
def test_raw_kernels_refuse_other_dtypes_dimensions_and_layouts(model, which, bad):
    x = random_step_inputs(np.random.default_rng(3), model)
    outs = dict(zip(("u", "state_next", "diag", "fault"), model.output_buffers("step"),
                    strict=True))
    (x if which in x else outs)[which] = bad
    with pytest.raises(TypeError, match="No matching definition"):
        model.kernels.step(*[x[k] for k in STEP_INPUTS], *outs.values())


@pytest.mark.parametrize("backend", ["numba", "casadi"])
@pytest.mark.parametrize("call, match", [
    (lambda a, q: a.mass_matrix(np.zeros(2)), r"q must have shape \(3,\), got shape \(2,\)"),
    (lambda a, q: a.coriolis(np.array([0.1]), q), r"q must have shape \(3,\)"),
    (lambda a, q: a.forward_dynamics(q, q, np.ones(2)), r"u must have shape \(3,\)"),
    (lambda a, q: a.mass_matrix(None), "q must be an array of 3 numbers, got None"),
    (lambda a, q: a.gravity(q[None, :]), r"q must have shape \(3,\), got shape \(1, 3\)"),
    (lambda a, q: a.bias(q, [0.0, np.nan, 0.0]), r"qd\[1\] = nan: every entry must be finite"),
    (lambda a, q: a.M0(np.array([True, False, True])), "q must hold real numbers"),
    (lambda a, q: a.f("abc", q), "q must be an array of 3 numbers"),
])
def test_numpy_wrappers_refuse_bad_arrays_by_name(backend, call, match):
    arm = load_model("arm3", backend=backend)
    with pytest.raises(ValueError, match=match):
        call(arm, np.array([0.1, 0.2, 0.3]))


def test_numpy_wrappers_take_lists_ints_and_read_only_arrays():
    arm = load_model("arm3")
    q = np.array([0.1, 0.2, 0.3])
    ro = q.copy()
    ro.flags.writeable = False
    for value in ([0.1, 0.2, 0.3], ro, np.array([0, 1, 2])):
        assert arm.mass_matrix(value).shape == (3, 3)
    assert np.array_equal(arm.mass_matrix([0.1, 0.2, 0.3]), arm.mass_matrix(q))


@pytest.mark.parametrize("name, value, match", [
    ("q", np.zeros(0), r"q must have shape \(3,\), got shape \(0,\)"),
    ("q", np.zeros(1), r"q must have shape \(3,\), got shape \(1,\)"),
    ("gains", np.zeros(8), r"gains must have shape \(9,\)"),
])
def test_checked_casadi_step_refuses_casadi_broadcasting_and_empty_arrays(name, value, match):
    arm = load_model("arm3", backend="casadi")
    x = random_step_inputs(np.random.default_rng(4), arm)
    x[name] = value
    with pytest.raises(ValueError, match=match):
        arm.step_kernel.call({k: x[k] for k in STEP_INPUTS})
    with pytest.raises(ValueError, match=match):
        arm.step_kernel(*[x[k] for k in STEP_INPUTS])


def test_cfunc_of_a_kernel_that_is_not_a_step_is_refused():
    from ftsm_fast.embed.cabi import step_cfunc

    with pytest.raises(UnknownController, match="has no controller 'mass_matrix'"):
        step_cfunc("arm3", "mass_matrix")


SINGULAR_URDF = """<?xml version="1.0"?>
<robot name="gimbal">
  <link name="base"/>
  <link name="a"/>
  <link name="b"><inertial><origin xyz="0 0 0.5"/><mass value="2"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
  </joint>
</robot>
"""


def test_a_posture_where_b_is_singular_is_named_as_such(tmp_path):
    """A point mass on joint 2's arm above joint 1's axis: B = diag(m L² sin² q2, m L²)
    (det B ∝ sin² q2), regular where the build tests it, singular at q2 = 0. The wrappers that
    solve with B say so, not 'values too large for float64?'."""
    from codegen.build import build

    (tmp_path / "gimbal.urdf").write_text(SINGULAR_URDF)
    build(tmp_path / "gimbal.urdf", tmp_path / "models")
    model = load_model(tmp_path / "models" / "gimbal")
    q2 = 0.4
    np.testing.assert_allclose(model.mass_matrix([0.1, q2]),
                               np.diag([2 * 0.25 * np.sin(q2) ** 2, 2 * 0.25]), atol=1e-15)
    for call in (lambda q: model.mass_matrix_inv(q), lambda q: model.f(q, [0.0, 0.0]),
                 lambda q: model.forward_dynamics(q, [0.0, 0.0], [1.0, 1.0]),
                 lambda q: model.M0(q), lambda q: model.Mprime(q)):
        with pytest.raises(ValueError, match=r"the mass matrix B is singular at this state, q ="
                                             r" \[0\.1 0\. *\]"):
            call([0.1, 0.0])
        assert np.all(np.isfinite(call([0.1, q2])))
