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
from ftsm_fast.core.validation import SpecError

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
    """Tables equal bit for bit, NaN equal to NaN (a run that never reached has t_settle NaN)."""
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


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_table_has_every_run_once_with_its_columns(reference):
    t = _table(reference)
    assert t.num_rows == 2 * 2 * 6
    keys = set(zip(t["controller"].to_pylist(), t["level_index"].to_pylist(),
                   t["run"].to_pylist(), strict=True))
    assert len(keys) == t.num_rows
    for col in ("noise_seed", "success", "diverged", "fault", "rms_error", "max_abs_u",
                "t_settle", "u_total_variation", "param_m_l1", "param_m_l3"):
        assert col in t.column_names
    # the torque limit holds in every run, and level 0 draws no mass (only the payload)
    assert max(t["max_abs_u"].to_pylist()) <= 2000.0
    lv0 = t.filter(t["level_index"].to_numpy() == 0)
    assert set(lv0["param_m_l1"].to_pylist()) == {10.0}
    assert len(set(lv0["param_m_l3"].to_pylist())) > 1  # the payload varies


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_controllers_meet_the_same_plants(reference):
    t = _table(reference)
    ctrl = np.array(t["controller"].to_pylist())
    for col in ("noise_seed", "param_m_l2", "param_I_l3"):
        v = t[col].to_numpy()
        np.testing.assert_array_equal(v[ctrl == "step"], v[ctrl == "baseline_ctc"])


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_two_workers_and_another_batch_size_give_the_same_table(reference, tmp_path):
    run_campaign(campaign_from_dict(SPEC, "spec"), tmp_path, workers=2, batch_size=4,
                 progress=False)
    assert _same(_table(tmp_path), _table(reference))


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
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


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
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


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_another_spec_into_the_same_folder_is_refused(reference):
    other = dict(SPEC, seed=4)
    with pytest.raises(CampaignError, match="another campaign"):
        run_campaign(campaign_from_dict(other, "spec"), reference, workers=1)


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_a_run_replays_exactly(reference):
    from ftsm_fast.sim.experiments import run_scenario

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


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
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
    assert (replayed["t_settle"] is None and np.isnan(row["t_settle"])) or \
        replayed["t_settle"] == pytest.approx(row["t_settle"], abs=1e-12)
    assert out["settings"]["plant_params"]["m_l1"] == row["param_m_l1"]
    assert main(["simulate", "--replay", str(reference), "baseline_ctc/9/2"]) == 2
    assert "level < 2" in capsys.readouterr().err


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_summary_has_intervals_percentiles_and_worst_runs(reference):
    s = json.loads((reference / "summary.json").read_text())
    assert len(s["groups"]) == 4
    for g in s["groups"]:
        assert g["runs"] == 6  # (the interval: test_the_summary_equals_an_independent_…)
        assert set(g["metrics"]["rms_error"]) == {"finite", "p5", "p50", "p95", "max"}
        assert len(g["worst"]) == 5
        rms = [w["rms_error"] for w in g["worst"]]
        assert rms == sorted(rms, reverse=True)
    for name in ("success_rate.png", "hist_rms_error.png", "hist_max_abs_u.png"):
        assert (reference / name).stat().st_size > 0


def test_wilson_interval_ends_exactly_at_0_and_1_and_is_scipys_everywhere():
    """At 0 and n successes the interval ends exactly at 0 and 1 (rounding would miss them);
    everywhere it is SciPy's Wilson interval, an independent implementation."""
    from scipy.stats import binomtest

    for n in (1, 2, 3, 7, 10, 50, 200, 1000, 2999):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            lo, hi = wilson(k, n)
            ci = binomtest(k, n).proportion_ci(method="wilson")
            np.testing.assert_allclose([lo, hi], [ci.low, ci.high], rtol=1e-12, atol=1e-15)
        assert wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0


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
    (dict(controllers=["nope"]), ["nope", "has no controller"]),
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

    folder = Path(__file__).resolve().parents[2] / "examples" / "campaigns"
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


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_unreachable_scheduler_is_a_clear_error(reference, tmp_path):
    import socket

    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CampaignError, match="cannot connect"):
        run_campaign(campaign_from_dict(SPEC, "spec"), tmp_path,
                     scheduler=f"tcp://127.0.0.1:{port}", progress=False)


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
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


# ---------------------------------------------------------------- folders that never mix results

def _copy(reference, tmp_path):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(reference, folder)
    return folder


def _batches(folder):
    return sorted((folder / "batches").glob("*.parquet"))


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_resume_refuses_batches_of_another_campaign(reference, tmp_path):
    """Campaign A's folder without its spec.json, run with spec B: no run executed and A's rows
    published under B's spec, once. Each batch carries its campaign's hash."""
    folder = _copy(reference, tmp_path)
    (folder / "spec.json").unlink()
    (folder / "runs.parquet").unlink()
    with pytest.raises(CampaignError, match=r"batches/c000-l000-r000000000-000000001\.parquet:"
                                            r" was computed for another campaign"):
        run_campaign(campaign_from_dict(dict(SPEC, seed=4), "spec"), folder, workers=1)
    assert not (folder / "runs.parquet").exists()


@pytest.mark.parametrize("source, target", [
    ("c000-l000-r000000001-000000002", "c000-l000-r000000000-000000001"),  # another run's rows
    ("c000-l001-r000000000-000000001", "c000-l000-r000000000-000000001"),  # another level's
    ("c001-l000-r000000000-000000001", "c000-l000-r000000000-000000001"),  # another controller
])
@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_a_batch_replaced_by_a_copy_of_another_is_refused_naming_it(reference, tmp_path, source,
                                                                     target):
    import shutil

    folder = _copy(reference, tmp_path)
    batches = folder / "batches"
    shutil.copy(batches / f"{source}.parquet", batches / f"{target}.parquet")
    with pytest.raises(CampaignError, match=f"{target}.parquet: does not hold the runs its name"):
        run_campaign(campaign_from_dict(SPEC, "spec"), folder, workers=1)


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_a_batch_whose_recorded_seed_is_not_its_runs_is_refused(reference, tmp_path):
    folder = _copy(reference, tmp_path)
    path = _batches(folder)[3]
    table = pq.read_table(path)
    seeds = table["noise_seed"].to_numpy().copy()
    seeds[0] += 1
    table = table.set_column(table.column_names.index("noise_seed"), "noise_seed",
                             pa_array(seeds))
    pq.write_table(table, path)  # (the campaign's hash kept in its metadata)
    run = int(table["run"][0].as_py())
    with pytest.raises(CampaignError, match=f"{path.name}: run {run} has noise seed {seeds[0]},"
                                            f" not the seed {seeds[0] - 1}"):
        run_campaign(campaign_from_dict(SPEC, "spec"), folder, workers=1)


def pa_array(values):
    import pyarrow as pa

    return pa.array(values)


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_overlapping_batches_are_refused_naming_both(reference, tmp_path):
    import shutil

    folder = _copy(reference, tmp_path)
    batches = folder / "batches"
    first = batches / "c000-l000-r000000000-000000001.parquet"
    shutil.copy(first, batches / "c000-l000-r000000000-000000002.parquet")
    with pytest.raises(CampaignError, match=r"its runs overlap those of"):
        run_campaign(campaign_from_dict(SPEC, "spec"), folder, workers=1)


@pytest.mark.parametrize("odd", ["copy_file", "folder", "foreign_table", "foreign_columns",
                                 "outside_runs", "not_parquet"])
@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_odd_files_in_batches_are_named_with_what_is_expected(reference, tmp_path, odd):
    import shutil

    import pyarrow as pa

    folder = _copy(reference, tmp_path)
    batches = folder / "batches"
    first = batches / "c000-l000-r000000000-000000001.parquet"
    meta = pq.read_schema(first).metadata
    if odd == "copy_file":
        shutil.copy(first, batches / "c000-l000-r000000000-000000001 (copy).parquet")
        words = r"\(copy\)\.parquet: not a batch file \(expected a file named cNNN-lNNN"
    elif odd == "folder":
        (batches / "c000-l000-r000000009-000000010.parquet").mkdir()
        words = r"r000000009-000000010\.parquet: not a batch file"
    elif odd == "foreign_table":
        pq.write_table(pa.table({"x": [1.0]}), batches / "c000-l000-r000000004-000000005.parquet")
        words = "r000000004-000000005.parquet: was computed for another campaign"
    elif odd == "foreign_columns":
        pq.write_table(pa.table({"x": [1.0]}).replace_schema_metadata(meta), first)
        words = r"r000000000-000000001\.parquet: does not have a batch's columns"
    elif odd == "outside_runs":
        shutil.copy(first, batches / "c000-l005-r000000000-000000001.parquet")
        words = "l005-r000000000-000000001.parquet: names runs outside this campaign"
    else:
        (batches / "c000-l000-r000000000-000000001.parquet").write_text("not parquet")
        words = "r000000000-000000001.parquet: not a readable Parquet file"
    with pytest.raises(CampaignError, match=words) as info:
        run_campaign(campaign_from_dict(SPEC, "spec"), folder, workers=1)
    assert "\n" not in str(info.value)


def test_a_second_campaign_into_a_running_campaigns_folder_is_refused_at_once(tmp_path):
    import fcntl
    import time

    tmp_path.joinpath("batches").mkdir()
    with open(tmp_path / ".lock", "w") as lock:  # a campaign running into the folder
        fcntl.flock(lock, fcntl.LOCK_EX)
        t0 = time.perf_counter()
        with pytest.raises(CampaignError, match="another campaign is running into this folder"):
            run_campaign(campaign_from_dict(SPEC, "spec"), tmp_path, workers=1)
        assert time.perf_counter() - t0 < 5.0
    assert list((tmp_path / "batches").iterdir()) == []


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_a_full_disk_is_one_line_and_the_rerun_resumes(reference, tmp_path, monkeypatch):
    import errno

    real = pq.write_table
    calls = []

    def full_after_three(table, where, *args, **kwargs):
        calls.append(where)
        if len(calls) > 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(table, where, *args, **kwargs)

    c = campaign_from_dict(SPEC, "spec")
    monkeypatch.setattr(pq, "write_table", full_after_three)
    with pytest.raises(CampaignError) as info:
        run_campaign(c, tmp_path, workers=1, batch_size=2, progress=False)
    message = str(info.value)
    assert "No space left on device" in message and "rerun the same command to resume" in message
    assert str(tmp_path / "batches") in message and "\n" not in message
    assert len(_batches(tmp_path)) == 3 and not list((tmp_path / "batches").glob("*.tmp"))
    monkeypatch.setattr(pq, "write_table", real)
    run_campaign(c, tmp_path, workers=1, batch_size=2, progress=False)
    assert _same(_table(tmp_path), _table(reference))


@pytest.mark.parametrize("field, value, words", [
    ("runs", "8", "field 'runs' must be an integer in 1..10000000, got '8'"),
    ("seed", 1e30, "field 'seed' must be an integer"),
    ("gains", [], "table [gains]: must be a table, got []"),
    ("duration", "2", "duration (s) must be a number, got '2'"),
    ("levels", ["a", 0.3], "field 'levels' entry 1 must be a number, got 'a'"),
    ("controllers", "step", "field 'controllers' must be a non-empty list"),
])
@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_replay_validates_spec_json_as_a_spec_file(reference, tmp_path, capsys, field, value,
                                                   words):
    folder = _copy(reference, tmp_path)
    spec = json.loads((folder / "spec.json").read_text())
    spec[field] = value
    (folder / "spec.json").write_text(json.dumps(spec))
    with pytest.raises(SpecError) as info:  # CampaignError, or SpecError of a shared check
        replay_settings(folder, "step/0/1")
    assert str(info.value).startswith(str(folder / "spec.json")) and words in str(info.value)
    assert main(["simulate", "--replay", str(folder), "step/0/1"]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_replay_refuses_a_spec_json_edited_into_another_campaign(reference, tmp_path):
    folder = _copy(reference, tmp_path)
    spec = json.loads((folder / "spec.json").read_text())
    spec["uncertainty"]["distribution"] = "normal"  # valid alone, but not what ran
    spec["settle_tol"] = 0.123
    (folder / "spec.json").write_text(json.dumps(spec))
    c = replay_settings(folder, "step/0/1")[0]  # a valid spec: the replay is of that spec
    assert c.settle_tol == 0.123


HUGE = 10 ** 400  # a TOML integer beyond float64


@pytest.mark.parametrize("change, words", [
    (dict(duration=HUGE), "duration (s) = 1000"),
    (dict(rate=HUGE), "rate (Hz) = 1000"),
    (dict(success_rms=HUGE), "field 'success_rms' = 1000"),
    (dict(settle_tol=HUGE), "field 'settle_tol' = 1000"),
    (dict(uncertainty={"m_l1": HUGE}), "m_l1 = 1000"),
    (dict(uncertainty={"payload": HUGE}), "payload (kg) = 1000"),
    (dict(realism={"noise_q": HUGE}), "noise_q = 1000"),
    (dict(realism={"lag": HUGE}), "lag = 1000"),
    (dict(realism={"delay": HUGE}), "delay (samples) must be an integer"),
    (dict(realism={"torque_limit": HUGE}), "torque_limit[0] = 1000"),
    (dict(sweep={"field": "uncertainty.masses", "levels": [0.1, HUGE]}),
     "field 'levels' entry 2 = 1000"),
    (dict(gains={"step": {"eps1": HUGE}}), "'eps1' = 1000"),
    (dict(scenario="track", track={"amp": HUGE}), "track: amp = 1000"),
    (dict(scenario="track", track={"home": [HUGE, 0.0, 0.0]}), "track: home[0] = 1000"),
    (dict(seed=HUGE), "field 'seed' must be an integer in 0..4294967295"),
    (dict(runs=HUGE), "field 'runs' must be an integer in 1..10000000"),
])
def test_campaign_numbers_beyond_float64_are_refused_by_field(change, words):
    spec = {k: v for k, v in SPEC.items() if k not in change}
    spec.update(change)
    with pytest.raises(SpecError) as info:
        campaign_from_dict(spec, "study.toml")
    assert str(info.value).startswith("study.toml") and words in str(info.value), info.value
    assert "too large for float64" in str(info.value) or "integer" in str(info.value)


@pytest.mark.parametrize("field", ["duration", "rate", "success_rms", "settle_tol"])
def test_a_campaign_number_given_as_a_string_says_it_must_be_a_number(field):
    with pytest.raises(SpecError, match="must be a number, got '2'"):
        campaign_from_dict(dict(SPEC, **{field: "2"}), "study.toml")


def test_spreads_that_can_draw_a_nonphysical_inertia_are_refused_up_front():
    """On the Panda, iyz1 spread by 10 drew inertias with a negative principal moment in 29 of
    50 runs, all simulated. Every corner of the spreads' box is checked (the positive
    semidefinite matrices are convex: the corners decide); a spread whose corners are physical
    is accepted."""
    spec = dict(model="panda", scenario="track", controllers=["step"], runs=2, duration=0.1,
                success_rms=0.1)
    with pytest.raises(CampaignError, match=r"the spreads \{'iyz1': 10.0\} can draw an inertia"
                                            r" of body 1 that is not positive semidefinite"):
        campaign_from_dict(dict(spec, uncertainty={"iyz1": 10.0}), "panda.toml")
    with pytest.raises(CampaignError, match="not positive semidefinite"):
        campaign_from_dict(dict(spec, uncertainty={"iyz1": 0.3, "distribution": "normal"},
                                sweep={"field": "uncertainty.izz1", "levels": [0.0, 0.3]}),
                           "panda.toml")
    campaign_from_dict(dict(spec, uncertainty={"iyz1": 0.3}), "panda.toml")
    # and the accepted spread draws only physical plants (an independent check per draw)
    from ftsm_fast.campaign import draw_plants

    c = campaign_from_dict(dict(spec, runs=200, uncertainty={"iyz1": 0.3, "ixy2": 0.9,
                                                               "masses": 0.3}), "panda.toml")
    params, _ = draw_plants(c, 0, range(200))
    panda = __import__("ftsm_fast").load_model("panda")
    for row in params:
        assert np.linalg.eigvalsh(panda.body_inertias(row)).min() >= 0.0


@pytest.mark.slow  # the campaigns of `reference` run on a local Dask cluster
def test_the_summary_equals_an_independent_computation_from_runs_parquet(reference):
    """summary.json is streamed batch by batch; every number in it is recomputed here from
    runs.parquet alone, with SciPy's Wilson interval."""
    from scipy.stats import binomtest

    s = json.loads((reference / "summary.json").read_text())
    t = pq.read_table(reference / "runs.parquet").to_pydict()
    assert s["total_runs"] == len(t["run"]) == 24
    for g in s["groups"]:
        rows = [i for i in range(len(t["run"])) if t["controller"][i] == g["controller"]
                and t["level_index"][i] == g["level_index"]]
        k = sum(bool(t["success"][i]) for i in rows)
        assert (g["runs"], g["successes"]) == (len(rows), k)
        ci = binomtest(k, len(rows)).proportion_ci(method="wilson")
        np.testing.assert_allclose(g["wilson95"], [ci.low, ci.high], rtol=1e-12, atol=1e-15)
        for metric in ("rms_error", "max_abs_u", "u_total_variation"):
            v = np.array([t[metric][i] for i in rows], float)
            v = v[np.isfinite(v)]
            assert g["metrics"][metric]["finite"] == v.size
            for p in (5, 50, 95):
                assert g["metrics"][metric][f"p{p}"] == pytest.approx(np.percentile(v, p),
                                                                       rel=1e-12)
        worst = sorted(rows, key=lambda i: -t["rms_error"][i])[:5]
        assert [w["run_id"] for w in g["worst"]] == \
            [f"{g['controller']}/{g['level_index']}/{t['run'][i]}" for i in worst]


def test_a_replays_figures_go_to_their_own_folder(tmp_path, monkeypatch):
    from ftsm_fast.__main__ import parse

    monkeypatch.chdir(tmp_path)
    args = parse(["simulate", "--replay", "somewhere", "step/0/17", "--plot"])
    assert args.out == tmp_path.joinpath("out", "replay", "step-0-17").relative_to(tmp_path)
    assert parse(["simulate", "A1", "--plot"]).out.as_posix() == "out/simulate"


def test_a_group_summary_streamed_batch_by_batch_is_the_one_of_all_its_runs_at_once():
    """The finish holds one batch at a time (its memory does not grow with the runs): the
    summary accumulated batch by batch, its percentiles by order statistics over the files, is
    exactly the summary of every run at once (NumPy's percentiles), ties and non-finite values
    included."""
    from ftsm_fast.campaign.results import SUMMARY_COLUMNS, GroupSummary, group_summary

    c = campaign_from_dict(dict(scenario="A1", controllers=["step"], runs=10, success_rms=0.01),
                           "spec")
    rng = np.random.default_rng(3)
    n = 2500
    col = {k: np.zeros(n) for k in SUMMARY_COLUMNS}
    col["run"] = np.arange(n)
    col["noise_seed"] = rng.integers(0, 2**31, n)
    col["success"] = rng.random(n) < 0.7
    col["diverged"] = rng.random(n) < 0.05
    col["reason"] = rng.integers(0, 4, n)
    col["fault"] = rng.integers(0, 3, n)
    for k in ("rms_error", "max_abs_u", "t_settle", "u_total_variation"):
        v = np.round(rng.lognormal(0, 3, n), 2)  # ties
        v[rng.random(n) < 0.05] = np.nan
        v[rng.random(n) < 0.02] = np.inf
        col[k] = v
    whole = group_summary(c, 0, 0, col)
    for k in ("rms_error", "max_abs_u", "t_settle", "u_total_variation"):  # NumPy's own
        v = col[k][np.isfinite(col[k])]
        assert whole["metrics"][k] == {"finite": v.size, "p5": np.percentile(v, 5),
                                       "p50": np.percentile(v, 50),
                                       "p95": np.percentile(v, 95), "max": v.max()}, k
    rms = np.where(np.isfinite(col["rms_error"]), col["rms_error"], np.inf)
    assert [w["run_id"] for w in whole["worst"]] == \
        [f"step/0/{i}" for i in np.argsort(-rms, kind="stable")[:5]]
    assert (whole["runs"], whole["successes"]) == (n, int(col["success"].sum()))
    streamed = GroupSummary(c, 0, 0)
    cuts = [0, 1, 700, 701, 1900, n]
    parts = [{k: v[a:b] for k, v in col.items()} for a, b in zip(cuts, cuts[1:], strict=False)]
    for part in parts:
        streamed.add(part)
    assert streamed.result(lambda metric: [p[metric] for p in parts]) == whole


def test_a_campaigns_joint_friction_reaches_every_plant_and_a_bad_one_names_the_field():
    from ftsm_fast.campaign.batch import simulate_batch_of

    spec = {"model": "pendubot", "scenario": "track", "controllers": ["step_free"], "runs": 3,
            "duration": 0.5, "success_rms": 0.05}
    plain = campaign_from_dict(spec, "spec")
    rubbing = campaign_from_dict(dict(spec, joint_friction=[[0.3, 0.2], [0.1, 0.1]]), "spec")
    assert "joint_friction" not in plain.to_dict()  # a spec without it hashes as before
    assert type(rubbing).from_dict(rubbing.to_dict()) == rubbing
    _, _, a = simulate_batch_of(plain, 0, "step_free", range(3))
    _, _, b = simulate_batch_of(rubbing, 0, "step_free", range(3))
    assert not np.allclose(a.rms_error, b.rms_error)
    with pytest.raises(CampaignError, match="joint_friction"):
        campaign_from_dict(dict(spec, joint_friction=[[0.3, 0.2]]), "spec")
