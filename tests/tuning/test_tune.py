"""Gain tuning: the search space is admissible by construction (no trial ever evaluates gains
outside the registry's ranges), one worker gives the same trials twice, a killed tune resumes to
the trials of an uninterrupted one, the Pareto front is the non-dominated set, best.toml round-
trips through ``simulate --gains``, a campaign's gains file and the C header, and every spec
error names its field."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftsm_fast.__main__ import main
from ftsm_fast.campaign import campaign_from_dict
from ftsm_fast.core.gains import GainError, gain_vector, gains_toml, read_gains_file
from ftsm_fast.core.loader import load_model
from ftsm_fast.core.registry import Gain
from ftsm_fast.tuning import TuneError, gains_of, metrics, run_tune, tuning_from_dict
from ftsm_fast.tuning.report import best_and_pareto
from ftsm_fast.tuning.space import default_range

pytestmark = pytest.mark.slow

#: A tiny tune: law 44 on A2 with masses within ±30 %, 8 runs of 0.5 s per trial.
SPEC = dict(scenario="A2", controllers=["step"], runs=8, seed=5, duration=0.5,
            success_rms=0.18, uncertainty={"masses": 0.3},
            tune={"trials": 12, "startup_trials": 4, "validation_runs": 8,
                  "gains": ["eps1", "alpha1", "k2"]})
ROOT = Path(__file__).resolve().parents[2]


def _toml(spec: dict) -> str:
    """The spec as TOML (flat fields, then the tables)."""
    def value(v):
        return json.dumps(v)
    lines = [f"{k} = {value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    for k, v in spec.items():
        if isinstance(v, dict):
            lines += [f"[{k}]", *(f"{a} = {value(b)}" for a, b in v.items())]
    return "\n".join(lines) + "\n"


def _trials(out: Path) -> list:
    return json.loads((out / "summary.json").read_text())["trials"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny tune on one worker."""
    out = tmp_path_factory.mktemp("tune") / "one"
    t = tuning_from_dict(SPEC, "spec")
    run_tune(t, out, workers=1, progress=False)
    return out


def test_default_ranges_follow_the_registry():
    """(0, ∞) gains: default/10 … ×10 on a log scale; a finite range narrowed by 1 % of its
    width at an open end; α1 searched as a fraction of ε1; δ̇ mode one of its choices."""
    t = tuning_from_dict(dict(SPEC, tune={"gains": ["eps1", "alpha1", "gamma_p", "eta_p",
                                                    "delta_dot_mode"]}), "spec")
    dims = {d.gain: d for d in t.space}
    assert (dims["eps1"].low, dims["eps1"].high, dims["eps1"].log) == \
        pytest.approx((0.52, 52.0, True))
    assert (dims["alpha1"].bound, dims["alpha1"].low, dims["alpha1"].high) == \
        ("eps1", 0.05, 0.95)
    assert (dims["gamma_p"].low, dims["gamma_p"].high, dims["gamma_p"].log) == \
        pytest.approx((1.01, 2.0, False))   # (1, 2]: the open end moves in
    assert (dims["eta_p"].low, dims["eta_p"].high) == pytest.approx((0.01, 1.0))
    assert dims["delta_dot_mode"].choices == (0.0, 1.0)
    # ε1 searched with α1 fixed at 2.9: the range starts above α1
    t = tuning_from_dict(dict(SPEC, tune={"gains": ["eps1"]}), "spec")
    assert t.space[0].low == pytest.approx(2.9 * 1.01)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_every_point_of_the_space_is_an_admissible_gain_set(unit):
    """Any point of the box maps to gains the registry accepts (α1 < ε1 by construction)."""
    t = _wide()
    params = {}
    for d, u in zip(t.space, unit, strict=False):
        params[d.param] = d.choices[int(u > 0.5)] if d.choices else \
            (d.low * (d.high / d.low) ** u if d.log else d.low + u * (d.high - d.low))
    gains = gains_of(t.space, params, t.fixed)
    gain_vector(load_model("arm3"), "step", gains)  # raises outside the ranges
    assert 0 < gains["alpha1"] < gains["eps1"]


_WIDE = []


def _wide():
    if not _WIDE:
        _WIDE.append(tuning_from_dict(dict(SPEC, tune={"gains": {
            "eps1": [0.01, 1000.0], "alpha1": {"fraction": [1e-6, 0.999999]}, "k2": {},
            "gamma_p": {}, "eta_p": {}, "delta_dot_mode": {}}}), "spec"))
    return _WIDE[0]


def test_default_range_of_a_gain_without_finite_bounds_is_clipped_to_the_registry():
    g = Gain(name="x", symbol="x", unit="", doc="", default=2.0, kind="real", low=0.0,
             high=None, low_open=True, high_open=True)
    assert default_range(g, 2.0) == pytest.approx((0.2, 20.0))
    g = dataclasses.replace(g, low=None, high=1.0, high_open=False)
    assert default_range(g, 0.5) == pytest.approx((0.05, 1.0))


@pytest.mark.parametrize("tune, words", [
    ({"gains": {"eps1": [1.0, 10.0]}}, ["corner", "eps1 = 1", "alpha1"]),
    ({"gains": {"eps1": {}, "alpha1": [1.0, 3.0]}}, ["alpha1", "fraction"]),
    ({"gains": {"alpha1": {"fraction": [0.0, 0.5]}, "eps1": {}}}, ["fraction", "(0, 1)"]),
    ({"gains": ["nope"]}, ["no gain 'nope'", "eps1"]),
    ({"gains": {"k2": [0.0, 1.0]}}, ["corner", "k2 = 0"]),
    ({"gains": {"k2": {"range": [0.1, 1.0], "log": "yes"}}}, ["log", "true or false"]),
    ({"gains": {"k2": [2.0, 1.0]}}, ["low must be below high"]),
    ({"gains": {"delta_dot_mode": [0, 1]}}, ["delta_dot_mode", "no range"]),
    ({"gains": []}, ["tune.gains", "required"]),
    ({"gains": ["k2"], "objectives": ["speed"]}, ["objectives", "success_lower"]),
    ({"gains": ["k2"], "validation_seed": 5}, ["validation_seed", "never saw"]),
    ({"gains": ["k2"], "trials": 0}, ["trials"]),
    ({"gains": ["k2"], "colour": 1}, ["colour"]),
    ({"gains": ["k2"], "objectives": [["rms_p95"]]}, ["objectives"]),
])
def test_spec_errors_name_their_field(tune, words):
    with pytest.raises(TuneError) as exc:
        tuning_from_dict(dict(SPEC, tune=tune), "spec.toml")
    assert "spec.toml" in str(exc.value)
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_a_tune_needs_one_controller_a_tune_table_and_no_gain_given_twice():
    with pytest.raises(TuneError, match="one controller"):
        tuning_from_dict(dict(SPEC, controllers=["step", "baseline_smc"]), "spec")
    with pytest.raises(TuneError, match=r"\[tune\] is required"):
        tuning_from_dict({k: v for k, v in SPEC.items() if k != "tune"}, "spec")
    with pytest.raises(TuneError, match="in one place"):
        tuning_from_dict(dict(SPEC, gains={"step": {"k2": 0.3}}), "spec")
    with pytest.raises(TuneError, match="law 31's exponents"):
        tuning_from_dict(dict(SPEC, controllers=["law31"], tune={"gains": ["gamma"]}), "spec")


def test_metrics_count_a_run_that_did_not_finish_as_infinite():
    cols = {"success": np.array([1, 1, 0, 0], bool), "diverged": np.array([0, 0, 0, 1], bool),
            "rms_error": np.array([0.001, 0.002, 0.3, np.nan]),
            "u_total_variation": np.array([10.0, 30.0, 20.0, np.inf]),
            "max_abs_u": np.array([1.0, 2.0, 3.0, 4.0])}
    m = metrics(cols)
    # Wilson lower bound of 2/4 at z = 1.96: (p + z²/2n − z√(p(1−p)/n + z²/4n²)) / (1 + z²/n)
    z = 1.959963984540054
    lo = (0.5 + z * z / 8 - z * math.sqrt(0.25 / 4 + z * z / 64)) / (1 + z * z / 4)
    assert m["success_lower"] == pytest.approx(lo, rel=1e-12)
    assert m["rms_p95"] == math.inf       # the unfinished run is the worst
    assert m["tv_u_median"] == 20.0       # a run's value, not an interpolation
    assert m["max_abs_u_p95"] == 4.0 and m["diverged"] == 1


def test_no_trial_evaluates_gains_outside_the_registry(reference):
    """Every trial's gains (as evaluated: the workers' campaign spec) pass the registry's
    checks and lie in the spec's box; trial 0 is the registry's gains exactly."""
    model = load_model("arm3")
    t = tuning_from_dict(SPEC, "spec")
    summary = json.loads((reference / "summary.json").read_text())
    assert len(summary["trials"]) == 12
    for row in summary["trials"]:
        gains = dict(t.fixed, **row["gains"])
        gain_vector(model, "step", gains)
        assert 0.52 <= gains["eps1"] <= 52.0 and 0.04 <= gains["k2"] <= 4.0
        assert 0.05 <= gains["alpha1"] / gains["eps1"] <= 0.95
    first = summary["trials"][0]
    assert first["registry_defaults"] and first["gains"] == {"eps1": 5.2, "alpha1": 2.9,
                                                             "k2": 0.4}


def test_one_worker_gives_the_same_trials_and_best_twice(reference, tmp_path):
    t = tuning_from_dict(SPEC, "spec")
    run_tune(t, tmp_path / "again", workers=1, progress=False)
    assert _trials(tmp_path / "again") == _trials(reference)
    a, b = (json.loads((f / "summary.json").read_text())["best"]
            for f in (reference, tmp_path / "again"))
    assert a == b
    assert (reference / "best.toml").read_text() == (tmp_path / "again" / "best.toml").read_text()


def test_an_interrupted_tune_resumes_to_the_same_trials(reference, tmp_path):
    t = tuning_from_dict(SPEC, "spec")

    def stop(told):
        if told == 5:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_tune(t, tmp_path / "cut", workers=1, progress=False, on_trial=stop)
    with pytest.raises(TuneError, match="--resume"):
        run_tune(t, tmp_path / "cut", workers=1, progress=False)
    summary = run_tune(t, tmp_path / "cut", workers=1, progress=False, resume=True)
    assert summary["timing"]["trials_told"] == 12 - 5
    assert _trials(tmp_path / "cut") == _trials(reference)


def test_a_tune_killed_inside_an_ask_resumes_to_the_same_trials(reference, tmp_path):
    """A kill while Optuna asks leaves a trial with only some of its parameters; the resume
    draws the rest as the uninterrupted ask did."""
    import optuna

    from ftsm_fast.tuning.study import sampler_for, storage_url

    t = tuning_from_dict(SPEC, "spec")
    out = tmp_path / "half"

    def stop(told):
        if told == 5:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_tune(t, out, workers=1, progress=False, on_trial=stop)
    study = optuna.load_study(study_name=t.study_name, storage=storage_url(out))
    # the state the next ask meets (trials 0-4 told, 5 running), then the ask cut short
    study.sampler = sampler_for(t, len(study.trials))
    trial = study.ask()
    t.space[0].suggest(trial)
    assert set(trial.params) == {t.space[0].param}
    run_tune(t, out, workers=1, progress=False, resume=True)
    assert _trials(out) == _trials(reference)


def test_a_finished_tune_extended_with_more_trials_validates_its_best(reference, tmp_path):
    import shutil

    out = tmp_path / "more"
    shutil.copytree(reference, out)
    summary = run_tune(tuning_from_dict(SPEC, "spec"), out, trials=16, workers=1,
                       progress=False, resume=True)
    assert summary["timing"]["trials_told"] == 4 and len(summary["trials"]) == 16
    assert summary["best"]["validation"]["folder"] == f"validation/trial-{summary['best']['trial']}"
    assert _trials(out)[:12] == _trials(reference)


def _complete(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
            return con.execute("select count(*) from trials where state = 'COMPLETE'"
                               ).fetchone()[0]
    except sqlite3.Error:  # not created yet, or locked by the writer
        return 0


def test_a_killed_tune_resumes_to_the_trials_of_an_uninterrupted_one(tmp_path):
    """SIGKILL of the command (and its workers) mid-way; ``--resume`` evaluates the trials
    asked but not told again and goes on: the trials equal an uninterrupted tune's."""
    spec = dict(SPEC, tune=dict(SPEC["tune"], trials=24))
    path = tmp_path / "spec.toml"
    path.write_text(_toml(spec))
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "ftsm_fast", "tune", str(path), "--out",
                             str(out), "--workers", "1"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while _complete(out / "study.db") < 4 and proc.poll() is None and \
            time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    cut = _complete(out / "study.db")
    assert 4 <= cut < 24, proc.stderr.read().decode()[-2000:]
    assert main(["tune", str(path), "--out", str(out), "--workers", "1", "--resume"]) == 0
    run_tune(tuning_from_dict(spec, "spec"), tmp_path / "whole", workers=1, progress=False)
    assert _trials(out) == _trials(tmp_path / "whole")


def test_another_spec_into_a_tunes_folder_is_refused(reference):
    other = dict(SPEC, seed=6)
    with pytest.raises(TuneError, match="another tune"):
        run_tune(tuning_from_dict(other, "spec"), reference, workers=1, progress=False,
                 resume=True)


def test_validation_meets_fresh_plants_the_same_for_tuned_and_registry_gains(reference):
    import pyarrow.parquet as pq

    summary = json.loads((reference / "summary.json").read_text())
    specs = {k: json.loads((reference / summary[k]["validation"]["folder"] / "spec.json")
                           .read_text()) for k in ("best", "default")}
    for k, s in specs.items():
        assert s["seed"] == 6 and s["runs"] == 8, k   # validation_seed = seed + 1
    assert specs["default"]["gains"]["step"] == summary["default"]["all_gains"]
    assert specs["best"]["gains"]["step"] == summary["best"]["all_gains"]
    params = [pq.read_table(reference / summary[k]["validation"]["folder"] / "runs.parquet")
              for k in ("best", "default")]
    cols = [c for c in params[0].column_names if c.startswith("param_")]
    assert params[0].select(cols).equals(params[1].select(cols))
    # and not the plants the search met
    from ftsm_fast.campaign import draw_plants

    searched, _ = draw_plants(tuning_from_dict(SPEC, "spec").campaign, 0, range(8))
    validated = np.column_stack([params[0][c].to_numpy() for c in cols])
    assert not np.any(np.all(np.isclose(searched[:, None], validated[None]), axis=2))


def test_the_best_is_the_best_trial_and_outputs_are_written(reference):
    """The best is read back from the study's own storage (Optuna's SQLite file, not the
    summary this code wrote): the highest success bound of the complete trials, ties broken
    as docs/tuning.md says; and with 3 searched gains over 12 trials whose objective varies,
    fANOVA's importances exist: one per searched parameter, each >= 0, summing to 1."""
    import optuna

    summary = json.loads((reference / "summary.json").read_text())
    for name in ("best.toml", "summary.md", "history.png", "pareto.png", "importances.png",
                 "study.db"):
        assert (reference / name).is_file(), name
    (name,) = optuna.get_all_study_names(f"sqlite:///{reference / 'study.db'}")
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{reference / 'study.db'}")
    done = [tr for tr in study.trials if tr.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == SPEC["tune"]["trials"]
    top = max(tr.values[0] for tr in done)
    def rank(tr):  # docs/tuning.md: ties by rms_p95, tv_u_median, max_abs_u_p95, the number
        m = tr.user_attrs["metrics"]
        return (*(np.inf if m[k] is None else m[k]
                  for k in ("rms_p95", "tv_u_median", "max_abs_u_p95")), tr.number)
    best = min((tr for tr in done if tr.values[0] == top), key=rank)
    assert summary["best"]["trial"] == best.number
    assert summary["best"]["values"][0] == top
    assert len({tr.values[0] for tr in done}) >= 2  # the objective varies: fANOVA can split
    imp = summary["importances"]["success_lower"]
    assert imp is not None and set(imp) == {"eps1", "alpha1_fraction", "k2"}
    assert all(v >= 0 for v in imp.values()) and sum(imp.values()) == pytest.approx(1.0)


def test_two_objectives_give_the_non_dominated_trials_as_the_pareto_front(tmp_path):
    spec = dict(SPEC, tune=dict(SPEC["tune"], objectives=["success_lower", "tv_u_median"],
                                population=4))
    t = tuning_from_dict(spec, "spec")
    summary = run_tune(t, tmp_path / "pareto", workers=1, progress=False)
    assert summary["sampler"] == "NSGA-II"
    pts = {r["trial"]: (-r["metrics"]["success_lower"], r["metrics"]["tv_u_median"])
           for r in summary["trials"]}

    def dominated(a):
        return any(b[0] <= a[0] and b[1] <= a[1] and b != a for b in pts.values())
    front = {p["trial"] for p in summary["pareto"]}
    assert front == {n for n, p in pts.items() if not dominated(p)}
    assert summary["best"]["trial"] in front


def test_best_toml_round_trips_through_simulate_campaign_and_header(reference, tmp_path,
                                                                     capsys):
    best = json.loads((reference / "summary.json").read_text())["best"]["all_gains"]
    assert read_gains_file(reference / "best.toml") == {"step": best}
    assert main(["simulate", "A2", "--duration", "0.2", "--gains",
                 str(reference / "best.toml")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["controller"] == "step" and out["settings"]["gains"] == best
    c = campaign_from_dict(dict(scenario="A2", controllers=["step", "baseline_ctc"], runs=2,
                                success_rms=0.01, gains=str(reference / "best.toml")), "c")
    assert c.gains == {"step": best}
    header = tmp_path / "gains.h"
    assert main(["gains", str(reference / "best.toml"), "--header", str(header)]) == 0
    text = header.read_text()
    values = [float(x) for x in text.split("ARM3_STEP_GAINS_TUNED {")[1].split("}")[0]
              .split(",")]
    model = load_model("arm3")
    assert np.array_equal(values, gain_vector(model, "step", best))


def test_a_gains_file_is_checked_naming_the_file_and_table(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[gains.step]\neps1 = "x"\n')
    assert main(["simulate", "A2", "--duration", "0.2", "--gains", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "eps1" in err
    bad.write_text(gains_toml({"step": {"eps1": 1.0, "alpha1": 2.0}}))
    assert main(["simulate", "A2", "--duration", "0.2", "--gains", str(bad)]) == 2
    assert "alpha1" in capsys.readouterr().err
    bad.write_text(gains_toml({"step": {"eps1": 9.0}}))
    assert main(["simulate", "A2", "--duration", "0.2", "--controller", "step_implicit",
                 "--gains", str(bad)]) == 2
    assert "no table [gains.step_implicit]" in capsys.readouterr().err
    assert main(["simulate", "A2", "--gains", str(tmp_path / "none.toml")]) == 2
    assert "no such gains file" in capsys.readouterr().err
    with pytest.raises(GainError, match="nothing else"):
        bad.write_text("eps1 = 3.0\n")
        read_gains_file(bad)


def test_best_and_pareto_of_one_objective_breaks_ties_by_the_error(reference):
    import optuna

    t = tuning_from_dict(SPEC, "spec")
    study = optuna.load_study(study_name=t.study_name,
                              storage=f"sqlite:///{reference / 'study.db'}")
    best, front = best_and_pareto(t, study)
    assert front == []
    tied = [tr for tr in study.trials if tr.values == best.values]
    assert all(best.user_attrs["metrics"]["rms_p95"] <= tr.user_attrs["metrics"]["rms_p95"]
               for tr in tied if tr.user_attrs["metrics"]["rms_p95"] is not None)


def test_example_tune_specs_are_valid(built_robots, tmp_path, monkeypatch):
    from ftsm_fast.tuning import load_tuning

    specs = sorted((ROOT / "examples" / "tuning").glob("*.toml"))
    assert len(specs) >= 5
    (tmp_path / "models").symlink_to(built_robots, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    for path in specs:
        t = load_tuning(path)
        assert t.trials >= 1 and t.space, path.name


def test_a_study_db_that_is_not_a_study_is_named(tmp_path):
    out = tmp_path / "junk"
    out.mkdir()
    (out / "study.db").write_text("not SQLite")
    with pytest.raises(TuneError, match="study.db: not a study"):
        run_tune(tuning_from_dict(SPEC, "spec"), out, workers=1, progress=False)


def test_switching_with_a_gains_file_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "A2", "--gains", str(tmp_path / "g.toml"), "--switching", "sat"])
    assert "--switching" in capsys.readouterr().err


def test_workers_and_scheduler_together_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["tune", "x.toml", "--out", str(tmp_path), "--workers", "2", "--scheduler",
              "tcp://127.0.0.1:8786"])
    assert "--workers" in capsys.readouterr().err


def test_a_fixed_bound_below_a_searched_gain_is_admissible_and_the_top_seed_is_accepted():
    """[gains.step] alpha1 = 10 with eps1 searched: eps1's range starts 1 % above 10 (docs), so
    the spec is admissible although the registry's ε1 (5.2) is below α1; and seed = 2³² − 1
    is a valid seed whose validation draws wrap around (seed + 1 overflowed before)."""
    spec = dict(SPEC, gains={"step": {"alpha1": 10.0}},
                tune=dict(SPEC["tune"], gains=["eps1"]))
    t = tuning_from_dict(spec, "spec")
    (eps1,) = t.space
    assert eps1.low == pytest.approx(10.1) and t.fixed["alpha1"] == 10.0
    with pytest.raises(TuneError, match="corner"):  # every point still checked: α1 above ε1's
        tuning_from_dict(dict(spec, tune=dict(SPEC["tune"], gains={"eps1": [1.0, 30.0]})),
                         "spec")
    t = tuning_from_dict(dict(SPEC, seed=2**32 - 1), "spec")
    assert t.validation_seed == 0


def test_the_registry_baseline_is_validated_with_the_registrys_own_gains(tmp_path):
    """A spec that fixes eps1 and alpha1: the row of those is the spec's, and the registry's own
    gains are validated as a row of their own (before: a row labelled registry ran the spec's)."""
    spec = dict(SPEC, gains={"step": {"eps1": 20.0, "alpha1": 17.7}},
                tune=dict(SPEC["tune"], trials=3, startup_trials=2, gains=["k2"]))
    out = tmp_path / "t"
    run_tune(tuning_from_dict(spec, "spec"), out, workers=1, progress=False)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["default"]["all_gains"]["eps1"] == 20.0
    registry = load_model("arm3").controllers["step"]
    assert summary["registry"]["all_gains"]["eps1"] == registry.gain("eps1").default
    ran = json.loads((out / summary["registry"]["validation"]["folder"] / "spec.json")
                     .read_text())
    assert ran["gains"]["step"] == summary["registry"]["all_gains"]
    text = (out / "summary.md").read_text()
    assert "| spec's fixed gains |" in text and "| registry |" in text


def test_a_tuned_gains_file_records_its_settings_and_simulate_uses_them(reference, tmp_path,
                                                                         capsys):
    """best.toml's [tuned] table holds the rate, duration and plant the gains were tuned at:
    simulate --gains runs at them unless told, and warns where told otherwise."""
    from ftsm_fast.core.gains import read_tuned

    best = reference / "best.toml"
    tuned = read_tuned(best)
    assert tuned["rate"] == 1000.0 and tuned["duration"] == 0.5 and tuned["scenario"] == "A2"
    assert main(["simulate", "A2", "--gains", str(best)]) == 0
    out = capsys.readouterr()
    settings = json.loads(out.out)["settings"]
    assert settings["rate"] == 1000.0 and settings["duration"] == 0.5
    assert "running at the tuned settings: rate 1000.0" in out.err
    assert main(["simulate", "A2", "--gains", str(best), "--rate", "2000"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "rate 2000.0 (tuned at 1000.0)" in err


def test_the_history_of_a_two_objective_tune_marks_its_pareto_trials(tmp_path, monkeypatch):
    from ftsm_fast.sim import plots

    made = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: made.setdefault(path.name, fig)
                        and path.name)
    summary = json.loads((ROOT / "docs/tuning/a2_success_tv/summary.json").read_text())
    plots.tune_figures(summary, tmp_path)
    labels = {line.get_label() for ax in made["history.png"].axes for line in ax.get_lines()}
    import matplotlib.pyplot as plt

    plt.close("all")
    assert "on the Pareto front" in labels and "best so far" not in labels
