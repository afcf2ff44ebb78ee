"""``python -m benchmarks.embedding [--json PATH] [--md PATH]``: the cost per control sample of
each route that embeds the controller in another engine, side by side in one run.

MuJoCo (arm3 A2 and the UR5's track at 10 kHz): ``mj_step`` from a plain C program
(``benchmarks/csrc/mujoco_plugin_cost.c``, a C loop: no Python) on the robot with plain motors
and ``ctrl`` = 0, and on the same robot with the controller plugin, in alternating rounds; their
difference is what the controller costs inside MuJoCo. Beside them our Python-driven loop
(``mujoco_sim.run_mujoco``: the kernel called from Python between ``mj_step`` calls). The FMU:
one ``fmi2DoStep`` through fmpy (ctypes), arm3. Drake (UR5 track at 1 kHz): the closed loop
with our ``LeafSystem`` against the same plant driven by the closed loop's torques replayed by
a system with the same events. Each figure is the median of ``REPEATS`` runs with its min and
max; a ratio or difference is formed within a repeat.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import spread

REPEATS = 5
COST = Path(__file__).resolve().parent / "csrc" / "mujoco_plugin_cost.c"


def _runner(folder: Path) -> Path:
    """``benchmarks/csrc/mujoco_plugin_cost.c``, compiled against the installed wheel."""
    from benchmarks.cbuild import OPT_FLAGS
    from ftsm_fast.embed.mujoco_plugin import mujoco_dirs

    include, libmujoco = mujoco_dirs()
    exe = folder / "mujoco_plugin_cost"
    subprocess.run(["cc", "-std=c99", *OPT_FLAGS, f"-I{include}", str(COST), str(libmujoco),
                    f"-Wl,-rpath,{libmujoco.parent}", "-lm", "-o", str(exe)], check=True)
    return exe


def _mj_step_ns(exe: Path, lib: Path, motors: Path, plugin: Path, steps: int) -> np.ndarray:
    """ns per mj_step of 20 rounds of ``steps`` steps, motors then plugin in each: (20, 2)."""
    out = subprocess.run([str(exe), str(lib), str(motors), str(plugin), "20", str(steps)],
                         capture_output=True, text=True, check=True).stdout
    return np.array([line.split() for line in out.splitlines()], dtype=float)


def mujoco_section(model_name: str, scenario: str, seconds: float, folder: Path,
                   exe: Path, repeats: int) -> dict:
    """ns per ``mj_step`` with motors and with the plugin (a C loop, the two interleaved in
    rounds; each repeat's figure the median of its rounds), per sample of the Python-driven
    loop, and the plugin's cost."""
    from ftsm_fast.core.loader import load_model
    from ftsm_fast.embed.mujoco_plugin import build_plugin, scenario_mjcf
    from ftsm_fast.embed.mujoco_sim import default_controller, robot_mjcf, run_mujoco
    from ftsm_fast.sim.experiments import scenario_for

    model = load_model(model_name)
    sc = scenario_for(model, scenario)
    lib = build_plugin(model, [default_controller(sc)], folder)
    plugin_xml, motor_xml = folder / f"{model_name}_plugin.xml", folder / f"{model_name}.xml"
    xml = scenario_mjcf(model, scenario)
    plugin_xml.write_text(xml)
    keyframe = xml[xml.index("  <keyframe>"):xml.index("</mujoco>")]  # the same start
    motor_xml.write_text(robot_mjcf(model, sc, 1e-4)[0].replace("</mujoco>",
                                                                 keyframe + "</mujoco>"))
    run_mujoco(scenario, duration=0.01, model=model)  # compiled once before timing
    motor, plugin, python, ratio, cost = [], [], [], [], []
    for _ in range(repeats):
        ns = _mj_step_ns(exe, lib, motor_xml, plugin_xml, max(int(seconds * 1e4) // 20, 1))
        motor.append(float(np.median(ns[:, 0])))
        plugin.append(float(np.median(ns[:, 1])))
        ratio.append(float(np.median(ns[:, 1] / ns[:, 0])))
        cost.append(float(np.median(ns[:, 1] - ns[:, 0])))  # paired: round by round
        spent = []  # two lengths: their difference leaves out the setup (MJCF, compile)
        for duration in (seconds / 2, seconds):
            start = time.perf_counter()
            run_mujoco(scenario, duration=duration, model=model)
            spent.append(time.perf_counter() - start)
        python.append((spent[1] - spent[0]) * 1e9 / (seconds / 2 * 1e4))
    return {"model": model_name, "scenario": scenario, "rate_hz": 1e4,
            "ns_mj_step_motors": spread(motor), "ns_mj_step_plugin": spread(plugin),
            "ns_plugin": spread(cost),
            "plugin_over_motors": spread(ratio), "ns_python_loop_sample": spread(python)}


def fmu_section(samples: int, folder: Path, repeats: int) -> dict:
    """ns per ``fmi2DoStep`` (with its ``fmi2SetReal`` of the inputs and ``fmi2GetReal`` of u)
    of arm3's FMU through fmpy."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from ftsm_fast.embed.fmu import build_fmu

    path = build_fmu("arm3", folder)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [vr[f"{b}[{i}]"] for b, k in (("q", 3), ("qd", 3), ("q_ref", 2), ("qd_ref", 2),
                                       ("qdd_ref", 2)) for i in range(1, k + 1)]
    outs = [vr["u[1]"], vr["u[2]"]]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(folder / "unzipped")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    values = [0.5, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 6.28, 0.0, 0.0, 0.0]
    ns, t = [], 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(samples):
            fmu.setReal(ins, values)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=1e-4)
            fmu.getReal(outs)
            t += 1e-4
        ns.append((time.perf_counter() - start) * 1e9 / samples)
    fmu.terminate()
    fmu.freeInstance()
    return {"model": "arm3", "ns_do_step": spread(ns)}


def _replay(torques: np.ndarray):
    """A Drake system with the controller's event structure (a periodic discrete update at
    1 kHz, a Python callback) that outputs the recorded ``torques`` ((K, n), sample k's at row
    k) instead of computing them."""
    from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

    class Replay(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            n = torques.shape[1]
            self.DeclareDiscreteState(n + 1)  # u, samples done
            self.DeclarePeriodicDiscreteUpdateEvent(1e-3, 0.0, self._sample)
            self.DeclareVectorOutputPort("torque", BasicVector(n), self._torque,
                                         {self.xd_ticket()})

        def _sample(self, context, discrete_state) -> EventStatus:
            x = discrete_state.get_mutable_vector().get_mutable_value()
            k = min(int(x[-1]), len(torques) - 1)
            x[:-1], x[-1] = torques[k], x[-1] + 1
            return EventStatus.Succeeded()

        def _torque(self, context, output) -> None:
            output.SetFromVector(context.get_discrete_state_vector().value()[:-1])

    return Replay()


def drake_section(seconds: float, repeats: int) -> dict:
    """µs per 1 kHz sample of Drake's UR5 closed around our ``LeafSystem``, and of the same
    plant driven by the closed loop's torques replayed (:func:`_replay`): the same motion,
    integrator steps and events, without the controller's computation."""
    import re
    from importlib import resources

    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from ftsm_fast.core.loader import load_model
    from ftsm_fast.embed.drake_system import controller_system, sine_reference_system
    from ftsm_fast.sim.experiments import scenario_for

    model = load_model("ur5")
    table = scenario_for(model, "track").ref_table
    urdf = (resources.files("ftsm_fast") / "robots" / "ur5_robot.urdf").read_text()
    urdf = re.sub(r"<(visual|collision)>.*?</\1>", "", urdf, flags=re.S)

    def simulator(torques=None):
        builder = DiagramBuilder()
        plant = builder.AddSystem(MultibodyPlant(0.0))
        Parser(plant).AddModelsFromString(urdf, "urdf")
        plant.Finalize()
        # both diagrams stop the integrator at every sample (here: a logger of the state)
        LogVectorOutput(plant.get_state_output_port(), builder, publish_period=1e-3)
        log = None
        if torques is None:
            ctrl = builder.AddSystem(controller_system(model, "step_locked", dt=1e-3))
            ref = builder.AddSystem(sine_reference_system(table))
            builder.Connect(plant.get_state_output_port(), ctrl.GetInputPort("state"))
            builder.Connect(ref.GetOutputPort("reference"), ctrl.GetInputPort("reference"))
            builder.Connect(ctrl.GetOutputPort("torque"), plant.get_actuation_input_port())
            log = LogVectorOutput(ctrl.GetOutputPort("torque"), builder, publish_period=1e-3)
        else:
            source = builder.AddSystem(_replay(torques))
            builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
        sim = Simulator(builder.Build())
        ResetIntegratorFromFlags(sim, "runge_kutta3", 1e-3)
        sim.get_mutable_integrator().set_target_accuracy(1e-10)
        return sim, log

    closed, replayed, ratio = [], [], []
    for _ in range(repeats):
        sim, log = simulator()
        start = time.perf_counter()
        sim.AdvanceTo(seconds)
        closed.append((time.perf_counter() - start) * 1e6 / (seconds * 1e3))
        sim, _ = simulator(log.FindLog(sim.get_context()).data()[:, 1:].T)  # u_k logged at k + 1
        start = time.perf_counter()
        sim.AdvanceTo(seconds)
        replayed.append((time.perf_counter() - start) * 1e6 / (seconds * 1e3))
        ratio.append(closed[-1] / replayed[-1])
    return {"model": "ur5", "scenario": "track", "rate_hz": 1e3,
            "us_sample_closed_loop": spread(closed), "us_sample_replayed": spread(replayed),
            "us_controller": spread(np.subtract(closed, replayed)),
            "closed_over_replayed": spread(ratio)}


def embedding(quick: bool = False, progress=print, repeats: int = REPEATS) -> dict:
    """Every section (``quick``: shorter runs and MuJoCo on arm3 alone, for the smoke test)."""
    seconds = 0.05 if quick else 1.0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        exe = _runner(folder)
        res = {"mujoco": []}
        robots = (("arm3", "A2"),) if quick else (("arm3", "A2"), ("ur5", "track"))
        for model, scenario in robots:
            progress(f"embedding: MuJoCo, {model}")
            res["mujoco"].append(mujoco_section(model, scenario, seconds, folder, exe, repeats))
        progress("embedding: FMU")
        res["fmu"] = fmu_section(200 if quick else 20_000, folder, repeats)
        progress("embedding: Drake")
        res["drake"] = drake_section(seconds, repeats)
    return res


def _f(s: dict, scale: float = 1.0, digits: int = 0) -> str:
    return (f"{s['median'] * scale:.{digits}f} ({s['min'] * scale:.{digits}f}–"
            f"{s['max'] * scale:.{digits}f})")


def markdown(res: dict) -> str:
    """The tables of the docs' embedding page."""
    lines = ["| MuJoCo (10 kHz) | mj_step, motors (ns) | mj_step, plugin (ns) | plugin (ns) |"
             " plugin ÷ motors | Python-driven loop, per sample (ns) |",
             "|---|---|---|---|---|---|"]
    for r in res["mujoco"]:
        lines.append(f"| {r['model']} {r['scenario']} | {_f(r['ns_mj_step_motors'])} |"
                     f" {_f(r['ns_mj_step_plugin'])} | {_f(r['ns_plugin'])} |"
                     f" {_f(r['plugin_over_motors'], digits=2)} |"
                     f" {_f(r['ns_python_loop_sample'])} |")
    d, f = res["drake"], res["fmu"]
    lines += ["", "| Drake, UR5 track (1 kHz) | closed loop (µs per sample) |"
              " torques replayed (µs per sample) | controller (µs) | closed ÷ replayed |",
              "|---|---|---|---|---|",
              f"| our LeafSystem | {_f(d['us_sample_closed_loop'], digits=1)} |"
              f" {_f(d['us_sample_replayed'], digits=1)} | {_f(d['us_controller'], digits=1)} |"
              f" {_f(d['closed_over_replayed'], digits=2)} |",
              "", "| FMU, arm3 (fmpy) | fmi2SetReal + fmi2DoStep + fmi2GetReal (ns) |",
              "|---|---|", f"| one sample | {_f(f['ns_do_step'])} |",
              "", f"Median (min–max) of {res['fmu']['ns_do_step']['repeats']} repeats."]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from ftsm_fast.cli import output_file

    parser = argparse.ArgumentParser(prog="python -m benchmarks.embedding", description=__doc__)
    parser.add_argument("--json", default=None, type=output_file, help="write the results")
    parser.add_argument("--md", default=None, type=output_file, help="write the tables")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    res = embedding(progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    table = markdown(res)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    if args.md:
        Path(args.md).write_text(table + "\n")
    return 0


if __name__ == "__main__":
    from ftsm_fast.cli import run as run_cli

    run_cli(main)
