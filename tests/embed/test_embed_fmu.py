"""`python -m ftsm_fast fmu` packages the generated C controller as an FMI 2.0 Co-Simulation FMU
that fmpy validates and that, co-simulated with our plant, commands exactly what the Python
controller commands (1e-9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from ftsm_fast import load_model
from ftsm_fast.core.gains import gain_vector
from ftsm_fast.core.scenarios import SCENARIOS
from ftsm_fast.embed.fmu import build_fmu

DT = 1e-4
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    return build_fmu("arm3", tmp_path_factory.mktemp("fmu"))


def test_fmu_passes_fmpy_validation(fmu_path):
    assert validate_fmu(str(fmu_path)) == []
    md = read_model_description(str(fmu_path))
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == "arm3_controller"
    names = {v.name for v in md.modelVariables}
    assert {"q[1]", "qd[3]", "q_ref[2]", "u[1]", "u[2]", "fault", "eps0", "m_l1"} <= names


def plant_step(model, q, qd, u, tau1):
    """The paper plant (eqs. 88–91) over one sample, RK4, u held."""
    p = dict(zip(model.param_names, model.params, strict=True))

    def accel(q, qd):
        qd_used = np.array([qd[0], qd[1], 0.0])
        torque = np.append(u, 0.0) - (p["f_d"] * qd_used + p["f_s"] * np.sign(qd_used) + tau1)
        qdd = model.forward_dynamics(q, qd_used, torque)
        qdd[2] = 0.0
        return qdd

    k1 = (qd, accel(q, qd))
    k2 = (qd + DT / 2 * k1[1], accel(q + DT / 2 * k1[0], qd + DT / 2 * k1[1]))
    k3 = (qd + DT / 2 * k2[1], accel(q + DT / 2 * k2[0], qd + DT / 2 * k2[1]))
    k4 = (qd + DT * k3[1], accel(q + DT * k3[0], qd + DT * k3[1]))
    return (q + DT / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            qd + DT / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def reference(t):
    w = 2 * np.pi
    s, c = np.sin(w * t), np.cos(w * t)
    return np.full(2, s), np.full(2, w * c), np.full(2, -w * w * s)


def _ports(vr: dict) -> tuple[list[int], list[int]]:
    """The value references of the inputs (q, q̇, q_d, q̇_d, q̈_d) and of u and the fault."""
    ins = [vr[f"{b}[{i}]"] for b, k in (("q", 3), ("qd", 3), ("q_ref", 2), ("qd_ref", 2),
                                       ("qdd_ref", 2)) for i in range(1, k + 1)]
    return ins, [vr["u[1]"], vr["u[2]"], vr["fault"]]


def _sample(fmu, ports, t, q, qd) -> tuple[np.ndarray, float]:
    """One fmi2DoStep at t from q, q̇ and the A1 reference: (u, fault)."""
    ins, outs = ports
    fmu.setReal(ins, list(np.concatenate([q, qd, *reference(t)])))
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=DT)
    u1, u2, f = fmu.getReal(outs)
    return np.array([u1, u2]), f


def test_fmu_cosimulation_matches_python_controller(fmu_path):
    """Scenario A1 for 0.2 s: FMU controller + our plant against the Numba step + our plant."""
    model = load_model("arm3")
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctrl")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ins, outs = _ports(vr)
    sc = SCENARIOS["A1"]
    gains = gain_vector(model, "step")  # the registry's defaults, as the FMU's parameters
    # the Python controller: our Numba step with the same initialisation as the FMU
    state = np.array([1.0, 1.0, 0.0, 0.0])
    u_py, state_next, diag, fault = model.output_buffers("step")
    q_f, qd_f = np.array(sc.q0), np.zeros(3)
    q_p, qd_p = q_f.copy(), qd_f.copy()
    e0 = q_f[:2] - reference(0.0)[0]
    worst_u, worst_q = 0.0, 0.0
    for k in range(2000):
        t = k * DT
        qr, qdr, qddr = reference(t)
        u_f, f = _sample(fmu, (ins, outs), t, q_f, qd_f)
        model.kernels.step(t, q_p, qd_p, state, qr, qdr, qddr, e0, gains, model.params, DT, u_py,
                           state_next, diag, fault)
        state[:] = state_next
        assert f == 0.0 and fault[0] == 0
        worst_u = max(worst_u, float(np.max(np.abs(u_f - u_py)) / max(np.max(np.abs(u_py)), 1)))
        q_f, qd_f = plant_step(model, q_f, qd_f, u_f, 1.0)
        q_p, qd_p = plant_step(model, q_p, qd_p, u_py.copy(), 1.0)
        worst_q = max(worst_q, float(np.max(np.abs(q_f - q_p))))
    fmu.terminate()
    fmu.freeInstance()
    assert worst_u < 1e-9 and worst_q < 1e-9


def test_the_fmu_runs_on_the_lumped_vector_of_the_parameters_set_before_initialisation_ends(
        fmu_path):
    """The FMU's step is the lumped twin: parameters set before fmi2ExitInitializationMode (and
    again after fmi2Reset) are lumped there; its command equals our lumped step's on the lumped
    vector of those parameters (1e-12 relative: the same expressions, two compilers)."""
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctrl")
    fmu.instantiate()
    ins, outs = _ports(vr)
    base = load_model("arm3")
    for m_l2 in (12.5, 7.0):  # the second after fmi2Reset: lumped again
        model = load_model("arm3", params={"m_l2": m_l2, "f_s": 0.01})
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["m_l2"], vr["f_s"]], [m_l2, 0.01])
        fmu.exitInitializationMode()
        gains = gain_vector(model, "step")
        u, state_next, diag, fault = model.output_buffers("step_lumped")
        q, qd = np.array([0.4, -0.3, 1.0]), np.array([0.2, 0.1, 0.0])
        state = np.concatenate([qd[:2] + 1.0, np.zeros(2)])  # z(0) = q̇(0) + δ(0), δ(0) = 1
        e0 = q[:2] - reference(0.0)[0]
        lumped = model.lump()
        assert not np.array_equal(lumped, base.lump())
        for k in range(200):
            t = k * DT
            qr, qdr, qddr = reference(t)
            u_f, f = _sample(fmu, (ins, outs), t, q, qd)
            model.kernels.step_lumped(t, q, qd, state, qr, qdr, qddr, e0, gains, lumped, DT, u,
                                      state_next, diag, fault)
            state[:] = state_next
            assert f == 0.0 and fault[0] == 0
            assert np.max(np.abs(u_f - u)) <= 1e-12 * max(np.abs(u).max(), 1.0)
            q, qd = plant_step(model, q, qd, u.copy(), 0.0)
        fmu.reset()
    fmu.freeInstance()


@pytest.mark.slow
def test_the_fmu_of_a_spatial_arm_passes_fmpy_validation(tmp_path):
    """`python -m ftsm_fast fmu --model ur5`: the same FMU source serves any built model."""
    path = build_fmu("ur5", tmp_path)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    names = {v.name for v in md.modelVariables}
    assert {"q[6]", "qd[6]", "q_ref[6]", "u[6]", "fault", "m1", "ixy6", "ia3"} <= names


def test_fmu_of_an_unbuilt_model_is_a_clear_error():
    from ftsm_fast.core.validation import SpecError

    with pytest.raises(SpecError, match="unknown model 'no_such_arm'.*codegen build"):
        build_fmu("no_such_arm")


FMI2_OK, FMI2_ERROR = 0, 3


@pytest.fixture
def slave(fmu_path):
    """An instantiated FMU (fmpy) whose logged error messages are collected."""
    from fmpy.fmi2 import calloc as fmi_calloc
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.fmi2 import free as fmi_free

    md = read_model_description(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctrl")
    messages = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg:
                                       messages.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmi_calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmi_free)
    fmu.instantiate(callbacks=cb)
    fmu.vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.messages = messages
    fmu.callbacks = cb  # keep the ctypes callbacks alive
    yield fmu
    fmu.freeInstance()


def _raw_step(fmu, component, t=0.0, h=1e-4):
    import ctypes

    fn = fmu.dll.fmi2DoStep
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn(component, t, h, 0)


def test_fmu_refuses_null_foreign_and_freed_instance_pointers(slave):
    import ctypes

    assert _raw_step(slave, None) == FMI2_ERROR
    foreign = ctypes.create_string_buffer(4096)
    assert _raw_step(slave, ctypes.addressof(foreign)) == FMI2_ERROR
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    assert _raw_step(slave, slave.component) == FMI2_OK
    slave.fmi2FreeInstance(slave.component)  # the library stays loaded (fmpy's freeInstance
    assert _raw_step(slave, slave.component) == FMI2_ERROR  # would unload it): refused
    slave.instantiate(callbacks=slave.callbacks)  # for the fixture's teardown


def test_fmu_refuses_setting_outputs_and_fixed_parameters_after_initialisation(slave):
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        slave.setReal([slave.vr["fault"]], [7.0])
    with pytest.raises(FMICallException):
        slave.setReal([slave.vr["u[1]"]], [1e9])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.setReal([slave.vr["m_l2"]], [-5.0])
    assert any("m_l2 is a fixed parameter" in m for m in slave.messages)
    slave.setReal([slave.vr["q[1]"]], [0.3])  # inputs stay settable


@pytest.mark.parametrize("name, value, words", [
    ("m_l2", -5.0, "m_l2 = -5 is out of range (0, inf)"),
    ("g0", -1.0, "g0 = -1 is out of range [0, inf)"),
    ("alpha1", 50.0, "alpha1 = 50 is out of range (0, 5.2)"),
    ("delta_dot_mode", 0.5, "delta_dot_mode = 0.5 is out of range [0, 1] (an integer)"),
    ("gamma_p", 0.5, "gamma_p = 0.5 is out of range (1, 2]"),
    ("delta0[1]", float("nan"), "delta0[1] = nan"),
])
def test_fmu_refuses_out_of_range_parameters_when_initialisation_ends(slave, name, value, words):
    from fmpy.fmi1 import FMICallException

    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([slave.vr[name]], [value])
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    assert any(words in m for m in slave.messages), slave.messages


def test_a_non_finite_first_sample_does_not_latch_a_fault(slave):
    vr = slave.vr
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    qr, qdr, qddr = reference(0.0)
    ins = [vr[f"q_ref[{i}]"] for i in (1, 2)] + [vr[f"qd_ref[{i}]"] for i in (1, 2)] + \
        [vr[f"qdd_ref[{i}]"] for i in (1, 2)]
    slave.setReal(ins, list(np.concatenate([qr, qdr, qddr])))
    slave.setReal([vr["q[1]"]], [float("nan")])
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=DT)
    assert slave.getReal([vr["fault"], vr["u[1]"]]) == [1.0, 0.0]
    slave.setReal([vr["q[1]"]], [0.5])
    slave.doStep(currentCommunicationPoint=DT, communicationStepSize=DT)
    fault, u1 = slave.getReal([vr["fault"], vr["u[1]"]])
    assert fault == 0.0 and u1 != 0.0
    # e(0) = 0.5 − q_d1 = 0.5 taken at this first finite sample, which starts the run: the
    # step's t is 0 there, so s = e(0)(1 − e^(−φ t)) = 0 (the global-sliding property)
    assert slave.getReal([vr["s[1]"]])[0] == 0.0


@pytest.mark.slow
def test_fmu_of_a_description_builds_it_once_then_reuses_the_build(tmp_path, monkeypatch):
    """One way from a description to a model (ensure_built): the FMU of a .toml that is not
    built builds it into ./models (as ``python -m codegen build --model`` would), and a second
    FMU of the unchanged file loads that build instead of building again."""
    monkeypatch.chdir(tmp_path)
    toml = tmp_path / "zz.toml"
    toml.write_text((REPO / "src/ftsm_fast/robots/arm3.toml").read_text().replace(
        'name = "arm3"', 'name = "zz"'))
    fmu = build_fmu(toml, tmp_path / "fmu")
    manifest = tmp_path / "models" / "zz" / "manifest.json"
    assert fmu.name == "zz_controller.fmu" and manifest.is_file()
    stamp = manifest.stat().st_mtime_ns
    assert build_fmu(toml, tmp_path / "fmu2").name == "zz_controller.fmu"
    assert manifest.stat().st_mtime_ns == stamp  # reused, not rebuilt
    toml.write_text(toml.read_text().replace("m_l = 10.0", "m_l = 9.0"))
    build_fmu(toml, tmp_path / "fmu3")
    assert manifest.stat().st_mtime_ns != stamp  # an edited description is built again


def _fresh_slave(fmu_path, name="ctrl"):
    md = read_model_description(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_an_experiment_starting_at_t0_commands_what_one_starting_at_0_commands(fmu_path):
    """The step's t is the time since the run started: an experiment whose startTime is 5 s
    gives, sample for sample, the command of one starting at 0 (before, its surface offset had
    decayed for 5 s already: s(0) ≠ 0 and another torque)."""
    model = load_model("arm3")
    runs = []
    for t0 in (0.0, 5.0):
        fmu, vr = _fresh_slave(fmu_path)
        fmu.setupExperiment(startTime=t0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        ports = _ports(vr)
        q, qd, us, s = np.array(SCENARIOS["A1"].q0), np.zeros(3), [], []
        for k in range(300):
            ins, outs = ports  # the reference in the run's own time
            fmu.setReal(ins, list(np.concatenate([q, qd, *reference(k * DT)])))
            fmu.doStep(currentCommunicationPoint=t0 + k * DT, communicationStepSize=DT)
            u1, u2, f = fmu.getReal(outs)
            assert f == 0.0
            us.append([u1, u2])
            s.append(fmu.getReal([vr["s[1]"]])[0])
            q, qd = plant_step(model, q, qd, np.array([u1, u2]), 1.0)
        fmu.terminate()
        fmu.freeInstance()
        runs.append((np.array(us), np.array(s)))
    assert runs[1][1][0] == 0.0
    assert np.allclose(runs[0][0], runs[1][0], rtol=1e-8, atol=1e-8)


def test_a_freed_handle_is_refused_after_its_slot_goes_to_a_new_instance(slave):
    old = slave.component
    slave.fmi2FreeInstance(old)
    slave.instantiate(callbacks=slave.callbacks)  # the freed slot, most likely
    assert slave.component != old
    assert _raw_step(slave, old) == FMI2_ERROR
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    assert _raw_step(slave, slave.component) == FMI2_OK


def test_concurrent_instantiations_never_share_an_instance(fmu_path):
    """8 threads instantiating and freeing at once (ctypes releases the GIL for each call):
    no instance is ever handed to two callers (before: 44 of 20,000 rounds)."""
    import ctypes
    import threading

    fmu, _ = _fresh_slave(fmu_path)
    md = read_model_description(str(fmu_path))
    inst, free = fmu.dll.fmi2Instantiate, fmu.dll.fmi2FreeInstance
    inst.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                     ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    inst.restype = ctypes.c_void_p
    free.argtypes, free.restype = [ctypes.c_void_p], None
    setup = fmu.dll.fmi2SetupExperiment
    setup.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                      ctypes.c_int, ctypes.c_double]
    held, lock, clashes, failures = {}, threading.Lock(), [], []
    guid = md.guid.encode()

    def worker(k):
        for _ in range(2500):
            h = inst(b"t", 1, guid, b"", None, 0, 0)  # 1: fmi2CoSimulation
            if not h:
                failures.append(k)
                continue
            with lock:
                if h in held:
                    clashes.append(h)
                held[h] = k
            if setup(h, 0, 0.0, float(k), 0, 0.0) != FMI2_OK:
                failures.append(k)
            with lock:
                del held[h]
            free(h)
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    fmu.freeInstance()
    assert clashes == [] and failures == []
