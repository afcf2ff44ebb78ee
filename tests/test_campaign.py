"""Campaigns on Dask: the result table is the same for 1 and 2 workers, any batch size, a
resumed campaign and one whose worker was killed; a run replays exactly; every spec error names
its field; the summary's intervals are Wilson's."""

from __future__ import annotations

import io
import json
import os
import signal

import numpy as np
import pyarrow.parquet as pq
import pytest

from ftsm_fast.__main__ import main
from ftsm_fast.campaign import (
    CampaignError,
    Progress,
    campaign_from_dict,
    load_campaign,
    replay_settings,
    run_campaign,
    wilson,
)
from ftsm_fast.spec import SpecError

SPEC = dict(scenario="A2", controllers=["step", "baseline_ctc"], runs=6, seed=3,
            duration=0.5, rate=1000.0, success_rms=0.05,
            uncertainty={"payload": 1.0},
            realism={"noise_q": 2e-4, "delay": 1, "torque_limit": 2000.0},
            sweep={"field": "uncertainty.masses", "levels": [0.0, 0.3]})


def _table(folder):
    """runs.parquet without its one measured column (wall time)."""
    t = pq.read_table(folder / "runs.parquet")
    return t.drop(["wall_s"])


def _same(a, b) -> bool:
    """Tables equal bit for bit, NaN equal to NaN (a run that never reached has t_reach NaN)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = (t[name].to_numpy(zero_copy_only=False) for t in (a, b))
        if x.dtype.kind == "f":
            if not np.array_equal(x.view(np.int64), y.view(np.int64)):  # bitwise, NaN too
                return False
        elif not np.array_equal(x, y):
            return False
    return True


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The campaign on one worker, 1 run per task."""
    out = tmp_path_factory.mktemp("campaign") / "one"
    run_campaign(campaign_from_dict(SPEC, "spec"), out, workers=1, batch_size=1,
                 progress=False)
    return out


def test_table_has_every_run_once_with_its_columns(reference):
    t = _table(reference)
    assert t.num_rows == 2 * 2 * 6
    keys = set(zip(t["controller"].to_pylist(), t["level_index"].to_pylist(),
                   t["run"].to_pylist(), strict=True))
    assert len(keys) == t.num_rows
    for col in ("noise_seed", "success", "diverged", "fault", "rms_error", "max_abs_u",
                "t_reach", "u_total_variation", "param_m_l1", "param_m_l3"):
        assert col in t.column_names
    # the torque limit holds in every run, and level 0 draws no mass (only the payload)
    assert max(t["max_abs_u"].to_pylist()) <= 2000.0
    lv0 = t.filter(t["level_index"].to_numpy() == 0)
    assert set(lv0["param_m_l1"].to_pylist()) == {10.0}
    assert len(set(lv0["param_m_l3"].to_pylist())) > 1  # the payload varies


def test_controllers_meet_the_same_plants(reference):
    t = _table(reference)
    ctrl = np.array(t["controller"].to_pylist())
    for col in ("noise_seed", "param_m_l2", "param_I_l3"):
        v = t[col].to_numpy()
        np.testing.assert_array_equal(v[ctrl == "step"], v[ctrl == "baseline_ctc"])


def test_two_workers_and_another_batch_size_give_the_same_table(reference, tmp_path):
    run_campaign(campaign_from_dict(SPEC, "spec"), tmp_path, workers=2, batch_size=4,
                 progress=False)
    assert _same(_table(tmp_path), _table(reference))


def test_an_interrupted_campaign_resumes_to_the_same_table(reference, tmp_path):
    c = campaign_from_dict(SPEC, "spec")

    def stop(count):
        if count == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(c, tmp_path, workers=2, batch_size=2, progress=False, on_batch=stop)
    written = list((tmp_path / "batches").glob("*.parquet"))
    assert len(written) == 3 and not (tmp_path / "runs.parquet").exists()
    # resumed with another batch size: only the missing runs run
    run_campaign(c, tmp_path, workers=1, batch_size=5, progress=False)
    assert _same(_table(tmp_path), _table(reference))
    for f in written:  # nothing already written was redone
        assert f.exists()


def test_a_killed_worker_costs_only_its_batches(reference, tmp_path):
    from distributed import Client, LocalCluster

    c = campaign_from_dict(SPEC, "spec")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        killed = []

        def kill(count):
            if count == 1:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        run_campaign(c, tmp_path, scheduler=cluster.scheduler_address, batch_size=2,
                     progress=False, on_batch=kill)
        assert killed
        # the nanny restarted the killed worker: a new process
        assert pids[0] not in client.run(os.getpid).values()
    assert _same(_table(tmp_path), _table(reference))


def test_another_spec_into_the_same_folder_is_refused(reference):
    other = dict(SPEC, seed=4)
    with pytest.raises(CampaignError, match="another campaign"):
        run_campaign(campaign_from_dict(other, "spec"), reference, workers=1)


def test_a_run_replays_exactly(reference):
    from ftsm_fast.experiments import run_scenario

    t = _table(reference)
    row = t.filter(np.array(t["controller"].to_pylist()) == "step").slice(9, 1).to_pylist()[0]
    run_id = f"step/{row['level_index']}/{row['run']}"
    c, ctrl, level, params, real = replay_settings(reference, run_id)
    assert real["seed"] == row["noise_seed"]
    names = [k[len("param_"):] for k in row if k.startswith("param_")]
    assert len(names) == len(params) == 24
    np.testing.assert_array_equal(params, [row[f"param_{n}"] for n in names])
    run = run_scenario(c.scenario, controller=ctrl, rate=c.rate, duration=c.duration,
                       realism=real, plant_params=params)
    e = run.traj.q[:, [0, 1]] - run.traj.q_ref
    late = run.traj.t >= run.traj.t[-1] / 2
    rms = np.sqrt((e[late] ** 2).mean(axis=0))
    np.testing.assert_allclose(rms, [row["rms_error_q1"], row["rms_error_q2"]], rtol=1e-9)
    assert np.abs(run.traj.u).max() == row["max_abs_u"]


def test_replay_from_the_command_line(reference, capsys):
    assert main(["simulate", "--replay", str(reference), "baseline_ctc/1/2"]) == 0
    out = json.loads(capsys.readouterr().out)
    t = _table(reference)
    row = [r for r in t.to_pylist() if r["controller"] == "baseline_ctc"
           and r["level_index"] == 1 and r["run"] == 2][0]
    np.testing.assert_allclose(out["rms_error"], [row["rms_error_q1"], row["rms_error_q2"]],
                               rtol=1e-9)
    replayed = out["campaign_row"]  # the table's own metrics, recomputed from the replay
    assert replayed["success"] == row["success"]
    for key in ("rms_error", "rms_error_q1", "rms_error_q2", "u_total_variation"):
        np.testing.assert_allclose(replayed[key], row[key], rtol=1e-9, err_msg=key)
    assert replayed["max_abs_u"] == row["max_abs_u"]
    assert (replayed["t_reach"] is None and np.isnan(row["t_reach"])) or \
        replayed["t_reach"] == pytest.approx(row["t_reach"], abs=1e-12)
    assert out["settings"]["plant_params"]["m_l1"] == row["param_m_l1"]
    assert main(["simulate", "--replay", str(reference), "baseline_ctc/9/2"]) == 2
    assert "level < 2" in capsys.readouterr().err


def test_summary_has_intervals_percentiles_and_worst_runs(reference):
    s = json.loads((reference / "summary.json").read_text())
    assert len(s["groups"]) == 4
    for g in s["groups"]:
        assert g["runs"] == 6
        lo, hi = g["wilson95"]
        assert lo <= g["success_rate"] <= hi
        assert (lo, hi) == wilson(g["successes"], g["runs"])
        assert set(g["metrics"]["rms_error"]) == {"finite", "p5", "p50", "p95", "max"}
        assert len(g["worst"]) == 5
        rms = [w["rms_error"] for w in g["worst"]]
        assert rms == sorted(rms, reverse=True)
    for name in ("success_rate.png", "hist_rms_error.png", "hist_max_abs_u.png"):
        assert (reference / name).stat().st_size > 0


def test_wilson_interval_ends_exactly_at_0_and_1():
    for n in range(1, 3000):
        lo, hi = wilson(n, n)
        assert hi == 1.0 and lo <= 1.0
        lo, hi = wilson(0, n)
        assert lo == 0.0 and hi >= 0.0


def test_wilson_interval_matches_published_values():
    # Wilson (1927) score interval, 95 %: 0/10 → [0, 0.2775], 5/10 → [0.2366, 0.7634]
    np.testing.assert_allclose(wilson(0, 10), (0.0, 0.2775), atol=5e-5)
    np.testing.assert_allclose(wilson(5, 10), (0.2366, 0.7634), atol=5e-5)
    np.testing.assert_allclose(wilson(10, 10), (0.7225, 1.0), atol=5e-5)


def test_progress_is_quiet_unless_a_terminal():
    quiet = io.StringIO()
    p = Progress(10, 0, quiet)
    p.add(5)
    p.close()
    assert quiet.getvalue() == ""

    class Tty(io.StringIO):
        def isatty(self):
            return True

    loud = Tty()
    p = Progress(10, 2, loud)
    p.add(4)
    assert "6/10 runs" in loud.getvalue() and "runs/s" in loud.getvalue()


@pytest.mark.parametrize("change, words", [
    (dict(scenario="C"), ["scenario", "'C'"]),
    (dict(controllers=[]), ["controllers"]),
    (dict(controllers=["step", "step"]), ["controllers", "distinct"]),
    (dict(controllers=["step_free"]), ["step_free", "does not apply"]),
    (dict(controllers=["nope"]), ["nope", "unknown controller"]),
    (dict(runs=0), ["runs"]),
    (dict(seed=-1), ["seed"]),
    (dict(rate=-5.0), ["rate"]),
    (dict(success_rms=0), ["success_rms"]),
    (dict(colour="red"), ["colour", "unknown field"]),
    (dict(uncertainty={"m_l1": 1.5}), ["m_l1", "< 1"]),
    (dict(uncertainty={"m_x": 0.1}), ["m_x", "unknown parameter"]),
    (dict(uncertainty={"payload": -1.0}), ["payload"]),
    (dict(realism={"noise_q": -1.0}), ["noise_q"]),
    (dict(realism={"jitter": 1.0}), ["[realism]", "jitter"]),
    (dict(realism={"failure_joint": 3}), ["failure_joint and failure_time"]),
    (dict(realism={"failure_joint": 2, "failure_time": 0.1}), ["failure_joint = 2", "[3]"]),
    (dict(realism={"failure_joint": 3, "failure_time": 9.0}), ["failure_time = 9.0"]),
    (dict(sweep={"field": "realism.velocity", "levels": [0, 1]}), ["sweep", "field"]),
    (dict(sweep={"field": "uncertainty.masses", "levels": []}), ["levels"]),
    (dict(sweep={"field": "uncertainty.masses", "levels": [0.1, 1.2]}),
     ["level 2", "masses = 1.2"]),
    (dict(gains={"step": {"k9": 1.0}}), ["k9"]),
    (dict(gains={"other": {}}), ["[gains]", "other"]),
    (dict(track={"amp": 0.1}), ["[track]", "scenario 'track' only"]),
    (dict(sweep={"field": "realism.delay", "levels": [0.5, 1.5]}), ["levels", "integers"]),
    (dict(uncertainty={"masses": 0.2}), ["[uncertainty]", "'masses' is swept"]),
    (dict(duration=0.005), ["5 samples", "at least 10"]),
    (dict(realism={"failure_joint": 3, "failure_time": 0.4, "detection_delay": 0.1}),
     ["take over at or after the last"]),
])
def test_spec_errors_name_their_field(change, words):
    spec = {k: v for k, v in SPEC.items() if k not in change}
    spec.update(change)
    with pytest.raises(SpecError) as err:  # CampaignError, or SpecError of a shared check
        campaign_from_dict(spec, "study.toml")
    msg = str(err.value)
    assert msg.startswith("study.toml")
    for w in words:
        assert w in msg, msg


def test_missing_fields_and_files_are_named(tmp_path):
    with pytest.raises(CampaignError, match="field 'runs' is required"):
        campaign_from_dict({k: v for k, v in SPEC.items() if k != "runs"}, "s.toml")
    with pytest.raises(CampaignError, match="no such campaign spec"):
        load_campaign(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("runs = [\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_campaign(bad)


def test_command_line_campaign_runs_a_spec_file(tmp_path, capsys):
    spec = tmp_path / "small.toml"
    spec.write_text('scenario = "A1"\ncontrollers = ["step"]\nruns = 3\nduration = 0.2\n'
                    'success_rms = 0.5\n[uncertainty]\nmasses = 0.1\n')
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out"), "--workers",
                 "1"]) == 0
    out = capsys.readouterr().out
    assert "step: success" in out and "runs.parquet" in out
    assert pq.read_table(tmp_path / "out" / "runs.parquet").num_rows == 3


def test_examples_are_valid_specs(built_robots, tmp_path, monkeypatch):
    """Every example spec validates, the UR5 one against the example robot built as its comment
    says (into ./models of the folder the command runs in)."""
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "examples" / "campaigns"
    specs = sorted(folder.glob("*.toml"))
    assert len(specs) >= 6
    (tmp_path / "models").symlink_to(built_robots, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    for path in specs:
        c = load_campaign(path)
        assert c.total_runs >= 1, path.name


@pytest.mark.parametrize("argv, words", [
    (["campaign", "x.toml", "--out", "o", "--workers", "2", "--scheduler", "tcp://h:1"],
     "--workers"),
    (["simulate", "--replay", "d", "step/0/0", "--rate", "100"], "--rate"),
    (["simulate"], "scenario (or --replay DIR RUN_ID)"),
])
def test_conflicting_command_line_options_are_refused(argv, words, tmp_path, monkeypatch,
                                                      capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("address", ["foo", "", "tcp://127.0.0.1:99999", "tcp://host",
                                     "http://h:80"])
def test_bad_scheduler_addresses_are_refused_before_any_work(address):
    from ftsm_fast.campaign import check_scheduler_address

    with pytest.raises(CampaignError, match="--scheduler"):
        check_scheduler_address(address)


def test_unreachable_scheduler_is_a_clear_error(reference, tmp_path):
    import socket

    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CampaignError, match="cannot connect"):
        run_campaign(campaign_from_dict(SPEC, "spec"), tmp_path,
                     scheduler=f"tcp://127.0.0.1:{port}", progress=False)


def test_a_damaged_or_other_campaign_folder_is_named(reference, tmp_path):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(reference, folder)
    with pytest.raises(CampaignError, match="differs in seed"):
        run_campaign(campaign_from_dict(dict(SPEC, seed=4), "spec"), folder, workers=1)
    (folder / "spec.json").write_text("{not json")
    with pytest.raises(CampaignError, match="spec.json: not a campaign's spec.json"):
        replay_settings(folder, "step/0/0")
    (folder / "spec.json").write_text("{}")
    with pytest.raises(CampaignError, match="fields missing: controllers"):
        run_campaign(campaign_from_dict(SPEC, "spec"), folder, workers=1)
