"""The controller inside Drake (``ftsm_fast.embed.drake_system``): a ``LeafSystem`` closed around
Drake's own ``MultibodyPlant`` of the UR5, parsed by Drake from the same URDF file our build
read (an engine and a parser no one here wrote), tracks as our simulator does.

Stated tolerance: q within 1e-8 rad over 1 s of ``track`` at 1 kHz (measured 6e-12 rad:
Drake integrates the plant with error-controlled RK3 at accuracy 1e-10 between the
controller's samples, our simulator with RK4 at 10 substeps), u within 1e-6 relative."""

from __future__ import annotations

import re
from importlib import resources

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import LogVectorOutput  # noqa: E402

from ftsm_fast.core.loader import load_model  # noqa: E402
from ftsm_fast.core.registry import UnknownController
from ftsm_fast.embed.drake_system import controller_system, sine_reference_system  # noqa: E402
from ftsm_fast.sim.experiments import run_scenario, scenario_for  # noqa: E402

RATE, DURATION = 1000.0, 1.0


def _ur5_plant(builder):
    """Drake's plant of the UR5 from the URDF of our build (its meshes dropped: Drake would
    look for their package; geometry plays no part in the dynamics)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    urdf = (resources.files("ftsm_fast") / "robots" / "ur5_robot.urdf").read_text()
    urdf = re.sub(r"<(visual|collision)>.*?</\1>", "", urdf, flags=re.S)
    plant = builder.AddSystem(MultibodyPlant(0.0))
    Parser(plant).AddModelsFromString(urdf, "urdf")
    plant.Finalize()
    return plant


@pytest.mark.slow
def test_the_drake_system_around_drakes_ur5_tracks_as_our_simulator():
    model = load_model("ur5")
    sc = scenario_for(model, "track")
    builder = DiagramBuilder()
    plant = _ur5_plant(builder)
    names = [plant.get_joint(j).name() for j in plant.GetJointIndices()][:model.m]
    assert names == [j["name"] for j in model.manifest["joints"]]  # the same joints, in order
    ctrl = builder.AddSystem(controller_system(model, "step_locked", dt=1.0 / RATE))
    ref = builder.AddSystem(sine_reference_system(sc.ref_table))
    builder.Connect(plant.get_state_output_port(), ctrl.GetInputPort("state"))
    builder.Connect(ref.GetOutputPort("reference"), ctrl.GetInputPort("reference"))
    builder.Connect(ctrl.GetOutputPort("torque"), plant.get_actuation_input_port())
    q_log = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=1.0 / RATE)
    u_log = LogVectorOutput(ctrl.GetOutputPort("torque"), builder, publish_period=1.0 / RATE)
    f_log = LogVectorOutput(ctrl.GetOutputPort("fault"), builder, publish_period=1.0 / RATE)
    simulator = Simulator(builder.Build())
    ResetIntegratorFromFlags(simulator, "runge_kutta3", 1.0 / RATE)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.AdvanceTo(DURATION)
    context = simulator.get_context()
    q = q_log.FindLog(context).data().T[:, :model.m]
    u = u_log.FindLog(context).data().T  # sample k's command logged at (k + 1)/RATE
    ours = run_scenario("track", controller="step_locked", model=model, rate=RATE,
                        substeps=10, duration=DURATION, plant="locked").traj
    k = len(ours.q)
    assert np.abs(q[:k] - ours.q).max() <= 1e-8
    assert np.abs(u[1:k + 1] - ours.u).max() <= 1e-6 * np.abs(ours.u).max()
    assert np.abs(q[-1] - sc.reference(DURATION)[0]).max() < 1e-2  # it tracks
    assert not np.any(f_log.FindLog(context).data())


def test_the_drake_systems_state_is_the_contexts_and_resets_with_it():
    """Two runs from a fresh default context give the same command: nothing of a run is held
    outside the context."""
    model = load_model("arm3")
    ctrl = controller_system(model, "step", dt=1e-3)
    outputs = []
    for _ in range(2):
        simulator = Simulator(ctrl)
        context = simulator.get_mutable_context()
        ctrl.GetInputPort("state").FixValue(context, np.r_[0.5, 0.5, 1.0, 0.0, 0.0, 0.0])
        ctrl.GetInputPort("reference").FixValue(context, np.r_[0.0, 1.0, 6.28, 0.0, 0.0, 0.0])
        simulator.AdvanceTo(0.0025)  # samples at 0, 1 and 2 ms
        outputs.append(ctrl.GetOutputPort("torque").Eval(context).copy())
        assert ctrl.GetOutputPort("fault").Eval(context)[0] == 0
    assert np.array_equal(outputs[0], outputs[1]) and np.abs(outputs[0]).max() > 0


def test_bad_settings_are_refused_naming_them():
    model = load_model("arm3")
    with pytest.raises(ValueError, match="dt"):
        controller_system(model, "step", dt=0.0)
    with pytest.raises(UnknownController, match="has no controller 'nope'"):
        controller_system(model, "nope", dt=1e-3)


def test_a_non_finite_first_sample_is_not_taken_as_the_start():
    """A NaN in the first update's state: u = 0 and fault 1, the run not started (before, e(0)
    = NaN was stored and every later update faulted); the first finite update starts it, with
    the time since then as the step's t."""
    model = load_model("arm3")
    ctrl = controller_system(model, "step", dt=1e-3)
    simulator = Simulator(ctrl)
    context = simulator.get_mutable_context()
    port = ctrl.GetInputPort("state")
    port.FixValue(context, np.r_[np.nan, 0.5, 1.0, 0.0, 0.0, 0.0])
    ctrl.GetInputPort("reference").FixValue(context, np.zeros(6))
    simulator.AdvanceTo(0.0015)  # updates at 0 and 1 ms
    assert ctrl.GetOutputPort("fault").Eval(context)[0] == 1
    assert not ctrl.GetOutputPort("torque").Eval(context).any()
    port.FixValue(context, np.r_[0.5, 0.5, 1.0, 0.0, 0.0, 0.0])
    simulator.AdvanceTo(0.0035)  # the run starts at 2 ms
    assert ctrl.GetOutputPort("fault").Eval(context)[0] == 0
    x = context.get_discrete_state_vector().value()
    assert np.isfinite(x).all() and x[-2] == pytest.approx(0.002)  # the time origin
