"""Our engine and DFKI's simulator run the same cases to the same end: DFKI's TVLQR entry
called from our compiled plant, and our generated law called from DFKI's simulator through the
adapter (one case of every criterion; the committed sample, benchmarks/realaigym_equivalence.py,
has 60)."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest

from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.benchmark import Settings, run_cases
from tests.helpers.dfki import dfki, entry, trajectory

#: One case of each criterion (and the nominal one): (criterion, parameter, index, repetition).
PICKS = (("nominal", "", 0, 0), ("model", "b1", 0, 0), ("measurement_noise", "", 10, 3),
         ("u_noise", "", 20, 0), ("u_responsiveness", "", 0, 0), ("delay", "", 8, 0),
         ("perturbation", "", 0, 7))


def _picked(robot):
    cases = P.cases(P.leaderboard_plant(robot), (P.NOMINAL, *P.CRITERIA))
    return [next(c for c in cases if (c.criterion, c.parameter, c.index, c.repetition) == k)
            for k in PICKS]


@pytest.mark.slow
def test_dfkis_tvlqr_entry_on_our_engine_ends_where_dfkis_simulator_ends():
    dfki()
    from ftsm_fast.realaigym.controllers import load_entry
    from ftsm_fast.testing.dfki import dfki_case

    robot = "pendubot"
    settings = Settings(robot, str(entry(robot)), "python", {}, None, None, P.CRITERIA, 0)
    picked = _picked(robot)
    ours = run_cases(asdict(settings), [asdict(c) for c in picked], keep_states=True)
    controller = load_entry(entry(robot))
    outcomes = set()
    for case, row in zip(picked, ours, strict=True):
        theirs = dfki_case(case, settings.plant(), controller)
        assert theirs.shape == row["states"].shape, case.case_id
        assert row["success"] == P.success(theirs[-1]), case.case_id
        assert np.max(np.abs(theirs - row["states"])) < 1e-6, case.case_id
        outcomes.add(row["success"])
    assert outcomes == {True, False}  # delay 8 succeeds, torque response 0.1 fails


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_our_generated_law_in_dfkis_simulator_through_the_adapter_ends_where_our_engine_ends(
        robot):
    dfki()
    from ftsm_fast.realaigym.dfki_adapter import GeneratedController
    from ftsm_fast.testing.dfki import dfki_case

    settings = Settings(robot, "step_free", "generated", {}, str(trajectory(robot)), None,
                        P.CRITERIA, 0)
    picked = [c for c in _picked(robot) if c.criterion in ("nominal", "u_noise", "delay")]
    ours = run_cases(asdict(settings), [asdict(c) for c in picked], keep_states=True)
    adapter = GeneratedController(robot, "step_free", trajectory(robot))
    for case, row in zip(picked, ours, strict=True):
        theirs = dfki_case(case, settings.plant(), adapter)
        assert adapter.faults == row["fault"] == 0, case.case_id
        assert theirs.shape == row["states"].shape
        assert row["success"] == P.success(theirs[-1])
        assert np.max(np.abs(theirs - row["states"])) < 1e-6, case.case_id


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_the_example_entry_runs_in_dfkis_folder_as_their_entries_do(robot, tmp_path):
    """examples/realaigym/con_ftsm_step_free.py copied into (a copy of) DFKI's leaderboard
    folder imports there, is a DFKI AbstractController, and runs DFKI's benchmarker."""
    import shutil
    from pathlib import Path

    dfki()
    from double_pendulum.analysis.benchmark import benchmarker
    from double_pendulum.controller.abstract_controller import AbstractController

    from ftsm_fast.realaigym.controllers import load_entry
    from tests.helpers.dfki import shared

    root = tmp_path / "dfki"
    shutil.copytree(shared("leaderboard"), root / "leaderboard")
    shutil.copytree(shared("data"), root / "data")
    folder = root / "leaderboard" / robot / "robustness_v2"
    example = Path(__file__).resolve().parents[2] / "examples" / "realaigym" / \
        "con_ftsm_step_free.py"
    shutil.copy(example, folder)
    controller = load_entry(folder / example.name)
    assert isinstance(controller, AbstractController)
    nominal = P.leaderboard_plant(robot)
    ben = benchmarker(controller=controller, x0=list(P.X0), dt=P.DT, t_final=P.T_FINAL,
                      goal=list(P.GOAL), epsilon=list(P.EPSILON), check_only_final_state=True)
    ben.set_model_parameter(mass=list(nominal.m), length=list(nominal.l), com=list(nominal.r),
                            damping=list(nominal.b), cfric=list(nominal.cf),
                            gravity=nominal.g, inertia=list(nominal.I),
                            motor_inertia=nominal.Ir, torque_limit=list(nominal.tl))
    res = ben.check_uresponsiveness_robustness(u_responses=[1.0])  # the nominal run
    settings = Settings(robot, "step_free", "generated", {}, str(trajectory(robot)), None,
                        P.CRITERIA, 0)
    nominal_case = P.cases(nominal, (P.NOMINAL,))[0]
    ours = run_cases(asdict(settings), [asdict(nominal_case)])[0]
    assert res["successes"] == [ours["success"]]
    assert controller.faults == 0


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_the_swingup_entry_in_dfkis_simulator_ends_where_our_engine_ends(robot):
    """The shipped tracker through TrackerController in DFKI's simulator, one case of each
    criterion: the same verdicts as our compiled loop, and on the nominal case the same states
    to 1e-6. Elsewhere the two simulators' rounding-level differences (their plant is not our
    generated one) grow: a falling run is chaotic, and under delay the reaching law's boundary
    layer settles into a limit cycle whose phase they shift."""
    dfki()
    from ftsm_fast.realaigym.dfki_adapter import TrackerController
    from ftsm_fast.realaigym.swingup import read_entry
    from ftsm_fast.testing.dfki import dfki_case

    e = read_entry("ftsm", robot)
    settings = Settings(robot, e.tracker, "tracker", e.gains, e.trajectory, e.params,
                        P.CRITERIA, 0)
    picked = _picked(robot)
    ours = run_cases(asdict(settings), [asdict(c) for c in picked], keep_states=True)
    adapter = TrackerController(robot, "ftsm")
    for case, row in zip(picked, ours, strict=True):
        adapter.init()
        theirs = dfki_case(case, settings.plant(), adapter)
        assert theirs.shape == row["states"].shape, case.case_id
        assert row["success"] == P.success(theirs[-1]), case.case_id
        if case.criterion == P.NOMINAL:
            assert adapter.faults == row["fault"] == 0
            assert np.max(np.abs(theirs - row["states"])) < 1e-6
    assert any(r["success"] for r in ours)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_the_swingup_example_entry_scores_in_dfkis_folder_with_their_benchmarker(robot,
                                                                                  tmp_path):
    """examples/realaigym/con_ftsm_swingup.py copied into (a copy of) DFKI's leaderboard folder:
    DFKI's benchmarker runs it on a handful of cases (three points of the torque-response sweep)
    and finds what our engine finds."""
    import shutil
    from pathlib import Path

    dfki()
    from double_pendulum.analysis.benchmark import benchmarker

    from ftsm_fast.realaigym.controllers import load_entry
    from ftsm_fast.realaigym.swingup import read_entry
    from tests.helpers.dfki import shared

    root = tmp_path / "dfki"
    shutil.copytree(shared("leaderboard"), root / "leaderboard")
    shutil.copytree(shared("data"), root / "data")  # sim_parameters.py reads a parameter file
    folder = root / "leaderboard" / robot / "robustness_v2"
    example = Path(__file__).resolve().parents[2] / "examples" / "realaigym" / \
        "con_ftsm_swingup.py"
    shutil.copy(example, folder)
    controller = load_entry(folder / example.name)
    nominal = P.leaderboard_plant(robot)
    ben = benchmarker(controller=controller, x0=list(P.X0), dt=P.DT, t_final=P.T_FINAL,
                      goal=list(P.GOAL), epsilon=list(P.EPSILON), check_only_final_state=True)
    ben.set_model_parameter(mass=list(nominal.m), length=list(nominal.l), com=list(nominal.r),
                            damping=list(nominal.b), cfric=list(nominal.cf),
                            gravity=nominal.g, inertia=list(nominal.I),
                            motor_inertia=nominal.Ir, torque_limit=list(nominal.tl))
    responses = [0.1, 0.48, 1.05]  # points of the torque-response sweep
    res = ben.check_uresponsiveness_robustness(u_responses=responses)
    e = read_entry("ftsm", robot)
    settings = Settings(robot, e.tracker, "tracker", e.gains, e.trajectory, e.params,
                        P.CRITERIA, 0)
    cases = [next(c for c in P.cases(nominal, ("u_responsiveness",))
                  if math.isclose(c.value, r)) for r in responses]
    ours = run_cases(asdict(settings), [asdict(c) for c in cases])
    assert list(res["successes"]) == [r["success"] for r in ours]
    assert any(res["successes"])
