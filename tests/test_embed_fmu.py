"""`python -m codegen fmu` packages the generated C controller as an FMI 2.0 Co-Simulation FMU
that fmpy validates and that, co-simulated with our plant, commands exactly what the Python
controller commands (1e-9)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from codegen.fmu import build_fmu
from ftsm_fast import load_model
from ftsm_fast.scenarios import GAINS_A, SCENARIOS

DT = 1e-4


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
    ins = [vr[f"{b}[{i}]"] for b, k in (("q", 3), ("qd", 3), ("q_ref", 2), ("qd_ref", 2),
                                       ("qdd_ref", 2)) for i in range(1, k + 1)]
    outs = [vr["u[1]"], vr["u[2]"], vr["fault"]]
    sc = SCENARIOS["A1"]
    gains = np.array([GAINS_A[k] for k in model.manifest["gains"]["step"]])
    # the Python controller: our Numba step with the same initialisation as the FMU
    obs = np.array([1.0, 1.0, 0.0, 0.0])
    u_py, obs_next, diag, fault = np.zeros(2), np.zeros(4), np.zeros(10), np.zeros(1, np.int64)
    q_f, qd_f = np.array(sc.q0), np.zeros(3)
    q_p, qd_p = q_f.copy(), qd_f.copy()
    e0 = q_f[:2] - reference(0.0)[0]
    worst_u, worst_q = 0.0, 0.0
    for k in range(2000):
        t = k * DT
        qr, qdr, qddr = reference(t)
        fmu.setReal(ins, list(np.concatenate([q_f, qd_f, qr, qdr, qddr])))
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=DT)
        u1, u2, f = fmu.getReal(outs)
        model.kernels.step(t, q_p, qd_p, obs, qr, qdr, qddr, e0, gains, model.params, DT, u_py,
                           obs_next, diag, fault)
        obs[:] = obs_next
        assert f == 0.0 and fault[0] == 0
        u_f = np.array([u1, u2])
        worst_u = max(worst_u, float(np.max(np.abs(u_f - u_py)) / max(np.max(np.abs(u_py)), 1)))
        q_f, qd_f = plant_step(model, q_f, qd_f, u_f, 1.0)
        q_p, qd_p = plant_step(model, q_p, qd_p, u_py.copy(), 1.0)
        worst_q = max(worst_q, float(np.max(np.abs(q_f - q_p))))
    fmu.terminate()
    fmu.freeInstance()
    assert worst_u < 1e-9 and worst_q < 1e-9


def test_fmu_of_an_unbuilt_model_is_a_clear_error():
    from ftsm_fast.spec import SpecError

    with pytest.raises(SpecError, match="not built into generated/.*python -m codegen build"):
        build_fmu("no_such_arm")
