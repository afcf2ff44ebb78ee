"""``python -m ftsm_fast realaigym``: what it writes, how it resumes, what it refuses, and that it
scores as DFKI's scoring functions score."""

from __future__ import annotations

import json
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from ftsm_fast.__main__ import main
from ftsm_fast.core.validation import SpecError
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.scores import criterion_scores
from tests.helpers.dfki import dfki


@pytest.fixture
def swing(tmp_path):
    """A reference file in DFKI's format: the actuated joint sweeps out and back."""
    t = np.arange(0.0, 6.0, 0.01)
    pos = 1.5 * np.sin(np.pi * t / 3.0) ** 2
    vel = 1.5 * np.pi / 3.0 * np.sin(2 * np.pi * t / 3.0)
    path = tmp_path / "trajectory.csv"
    rows = ["time,pos1,pos2,vel1,vel2,tau1,tau2"]
    rows += [f"{a},{b},{b},{c},{c},0,0" for a, b, c in zip(t, pos, vel, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_the_command_writes_the_leaderboards_files_and_a_rerun_resumes(swing, tmp_path, capsys,
                                                                      monkeypatch):
    monkeypatch.setitem(sys.modules, "double_pendulum", None)  # our laws never need DFKI's
    out = tmp_path / "out"
    argv = ["realaigym", "pendubot", "--trajectory", str(swing), "--criteria",
            "nominal,delay,u_responsiveness", "--workers", "0", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "delay" in printed and "nominal: success" in printed
    cases = pd.read_parquet(out / "cases.parquet")
    assert len(cases) == 1 + 21 + 21 and cases.case_id.is_unique
    scores = yaml.safe_load((out / "scores.yml").read_text())
    assert set(scores) == {"delay", "u_responsiveness"}
    for c in scores:
        assert scores[c] == cases[cases.criterion == c].success.mean()
    score = json.loads((out / "score.json").read_text())
    assert set(score["nominal"]) == {"success", "swingup_time", "final_state"}
    assert score["nominal"]["final_state"] == cases[cases.criterion == "nominal"][
        ["q1", "q2", "qd1", "qd2"]].iloc[0].tolist()
    assert score["timing"]["cases_run"] == 43 and "overall" not in score
    assert (out / "scores.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "AR-EAPO" in report and "TVLQR" in report and "**this run**" in report
    assert main(argv) == 0  # a rerun reads the batches back, runs nothing
    again = json.loads((out / "score.json").read_text())
    assert again["timing"]["cases_run"] == 0 and again["criteria"] == score["criteria"]
    assert main([*argv[:-2], "--seed", "1", "--out", str(out)]) == 2
    assert "holds another benchmark" in capsys.readouterr().err


@pytest.mark.slow
def test_dask_workers_give_the_rows_one_process_gives(swing, tmp_path):
    rows = {}
    for workers in ("0", "2"):
        out = tmp_path / workers
        assert main(["realaigym", "acrobot", "--trajectory", str(swing), "--criteria",
                     "u_noise", "--workers", workers, "--out", str(out)]) == 0
        rows[workers] = pd.read_parquet(out / "cases.parquet").drop(columns="wall_s")
    pd.testing.assert_frame_equal(rows["0"], rows["2"])
    assert rows["0"].seed.is_unique and len(rows["0"]) == 210


def test_bad_requests_are_refused_naming_the_option(swing, tmp_path, capsys, monkeypatch):
    out = str(tmp_path / "o")
    assert main(["realaigym", "pendubot", "--out", out]) == 2
    assert "--trajectory" in capsys.readouterr().err
    assert main(["realaigym", "pendubot", "--controller", "nosuch", "--trajectory", str(swing),
                 "--out", out]) == 2
    assert "nosuch" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["realaigym", "pendubot", "--criteria", "model,speed", "--out", out])
    assert "speed" in capsys.readouterr().err
    entry = tmp_path / "con_mine.py"
    entry.write_text("controller = None\n")
    for name in ("double_pendulum", "double_pendulum.controller",
                 "double_pendulum.controller.abstract_controller"):
        monkeypatch.setitem(sys.modules, name, None)  # DFKI's package not installed
    from ftsm_fast.realaigym.controllers import load_entry

    with pytest.raises(SpecError, match="pip install"):
        load_entry(entry)
    sys.modules.pop("ftsm_fast.realaigym.dfki_adapter", None)
    with pytest.raises(ImportError, match="pip install"):
        import ftsm_fast.realaigym.dfki_adapter  # noqa: F401
    sys.modules.pop("ftsm_fast.realaigym.dfki_adapter", None)


def test_the_scores_are_those_dfkis_scoring_functions_give():
    dfki()
    from double_pendulum.analysis import benchmark_scores as theirs

    rng = np.random.default_rng(5)
    cases = P.cases(P.leaderboard_plant("acrobot"))
    df = pd.DataFrame([dict(vars(c), success=bool(rng.random() < 0.55)) for c in cases])
    res = {"model_robustness": {p: {"successes": list(df[(df.criterion == "model")
                                                          & (df.parameter == p)].success)}
                                for p in P.MODEL_PARAMETERS},
           "meas_noise_robustness": {"None": {"successes": df[
               df.criterion == "measurement_noise"].success.to_numpy().reshape(21, 10)}},
           "u_noise_robustness": {"successes": df[df.criterion == "u_noise"].success
                                  .to_numpy().reshape(21, 10)},
           "u_responsiveness_robustness": {"successes": list(df[
               df.criterion == "u_responsiveness"].success)},
           "delay_robustness": {"successes": list(df[df.criterion == "delay"].success)},
           "perturbation_robustness": {"successes": list(df[
               df.criterion == "perturbation"].success)}}
    ours = criterion_scores(df)
    assert ours["model"]["score"] == pytest.approx(theirs.get_model_score(res), abs=0)
    assert ours["measurement_noise"]["score"] == theirs.get_measurement_noise_score(res)
    assert ours["u_noise"]["score"] == theirs.get_unoise_score(res)
    assert ours["u_responsiveness"]["score"] == theirs.get_uresponsiveness_score(res)
    assert ours["delay"]["score"] == theirs.get_delay_score(res)
    assert ours["perturbation"]["score"] == theirs.get_perturbation_score(res)
    lo, hi = ours["perturbation"]["interval95"]
    assert lo < ours["perturbation"]["score"] < hi
