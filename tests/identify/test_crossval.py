"""Identification II on synthetic logs of a known double pendulum (DFKI's plant equations with
the lab's model_1.0, its Coulomb friction in our models' law, torques and velocities measured
with noise): every
estimator (OLS, WLS, IDIM-IV, the physical fit) recovers the truth's torques; the free
simulation of the truth reproduces a trajectory SciPy integrates from DFKI's own forward
dynamics; the cross-validation picks its lowest score and the written model is that choice's fit;
the DFKI parameter file written from a model gives the model's torques; the spec's [cv] errors
name the field."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from ftsm_fast.__main__ import main as cli_main
from ftsm_fast.core.parameters import COULOMB_VELOCITY
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import read_parameters
from ftsm_fast.identify import dfki, freesim
from ftsm_fast.identify.spec import read_spec
from tests.helpers.dfki import dfki as dfki_package

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples/identification/double_pendulum"
TRUTH = read_parameters(ROOT / "src/ftsm_fast/robots/dfki/model_1.0.yml")
RATE = 500.0


def _trajectory(seed: int, duration: float = 16.0):
    """q, q̇, q̈ (N, 2) of a Fourier series per joint (exact derivatives) and t (N,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1 / RATE)
    w = 2 * np.pi * 0.1 * np.arange(1, 6)
    a, b = rng.normal(0, 0.25, (2, 2, 5)) / np.arange(1, 6)
    q = np.stack([(a[j] * np.sin(np.outer(t, w)) + b[j] * np.cos(np.outer(t, w))).sum(1)
                  for j in range(2)], 1)
    qd = np.stack([(a[j] * w * np.cos(np.outer(t, w)) - b[j] * w * np.sin(np.outer(t, w))).sum(1)
                   for j in range(2)], 1)
    qdd = np.stack([-(a[j] * w ** 2 * np.sin(np.outer(t, w))
                      + b[j] * w ** 2 * np.cos(np.outer(t, w))).sum(1) for j in range(2)], 1)
    return t, q + np.array([0.3, -0.5]), qd, qdd


def _truth_torque(q, qd, qdd, truth=TRUTH):
    """τ of the truth (default DFKI's plant of model_1.0) with the Coulomb law our models
    carry, c_f tanh(q̇ / v_c)."""
    return dfki.plant_torque(truth, q, qd, qdd, coulomb=np.tanh(qd / COULOMB_VELOCITY))


def _write_log(path: Path, seed: int, truth=TRUTH) -> None:
    t, q, qd, qdd = _trajectory(seed)
    tau = _truth_torque(q, qd, qdd, truth)
    rng = np.random.default_rng(100 + seed)
    qd_meas = qd + rng.normal(0, 0.05, qd.shape)
    tau_meas = tau + rng.normal(0, 0.03, tau.shape)
    rows = ["time,pos_meas1,pos_meas2,vel_meas1,vel_meas2,tau_meas1,tau_meas2"]
    rows += [",".join(repr(float(x)) for x in (t[k], *q[k], *qd_meas[k], *tau_meas[k]))
             for k in range(len(t))]
    path.write_bytes(gzip.compress(("\n".join(rows) + "\n").encode()))


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Three synthetic logs and a spec around them (the lab's URDF as the structure)."""
    folder = tmp_path_factory.mktemp("synthetic")
    for k in range(3):
        _write_log(folder / f"log{k}.csv.gz", k)
    text = (EXAMPLE / "identify.toml").read_text()
    head, columns = text.split("[columns]")
    spec = "\n".join([
        f'model = "{EXAMPLE / "double_pendulum.urdf"}"',
        'data = ["log0.csv.gz", "log1.csv.gz", "log2.csv.gz"]',
        f'dfki = "{ROOT / "src/ftsm_fast/robots/dfki/model_1.0.yml"}"',
        'friction_filter = "parallel"',
        "[cv]", 'fit = ["ols", "physical"]', "cutoff_hz = [5.0, 8.0]", "offset = [false]",
        'friction_filter = ["plain"]', 'coulomb_law = ["tanh"]', "[columns]" + columns])
    (folder / "spec.toml").write_text(spec)
    return folder


def _truth_rmse(folder: Path, structure, truth=TRUTH) -> tuple[np.ndarray, np.ndarray]:
    """The torque RMSE (m,) of a fit's standard values (report.json: a model or not) against
    the truth's on fresh states, and the truth's torque standard deviation (m,)."""
    report = json.loads((folder / "report.json").read_text())
    names = structure.manifest["regressor"]["standard"]
    pi = np.array([report["standard"].get(n, 0.0) for n in names])
    _, q, qd, qdd = _trajectory(9, 4.0)
    ours = structure.regressor(q, qd, qdd) @ pi
    truth = _truth_torque(q, qd, qdd, truth)
    return np.sqrt(np.mean((ours - truth) ** 2, axis=0)), truth.std(axis=0)


@pytest.fixture(scope="module")
def structure(tmp_path_factory):
    from ftsm_fast.core.building import ensure_built

    return ensure_built(EXAMPLE / "double_pendulum.urdf", tmp_path_factory.mktemp("s"),
                        replace=True)


@pytest.mark.parametrize("fit", ["ols", "wls", "iv", "physical"])
def test_every_estimator_recovers_the_truths_torques_from_noisy_logs(synthetic, structure,
                                                                     tmp_path, fit):
    spec = synthetic / f"{fit}.toml"
    spec.write_text((synthetic / "spec.toml").read_text().replace(
        'friction_filter = "parallel"', f'friction_filter = "parallel"\nfit = "{fit}"'))
    out = tmp_path / "out"
    assert cli_main(["identify", str(spec), "--out", str(out)]) == 0
    rmse, scale = _truth_rmse(out, structure)
    # within 6 % of each joint's torque spread; noise: 0.03 N m on τ, 0.05 rad/s on q̇ (five
    # times the Coulomb law's v_c: the friction of the noisy velocity, filtered, is not quite
    # that of the true one near a reversal)
    assert np.all(rmse < 0.06 * scale), (fit, rmse, scale)


def test_a_coupled_structure_identifies_a_coupled_truth_and_writes_its_coupling(tmp_path):
    """A truth whose elbow rotor is big (I_r = 3e-3, g_r = 6: M12 is g_r I_r = 0.018 below
    I2 + m2 l1 r2 cos q2). With ``rotor_coupling = ["Joint2"]`` the physical fit estimates κ_2,
    writes it into the model (which loads with it, its inverse dynamics the fit's Y π) and
    recovers the truth's torques; without, the fit is the same in torque — κ adds no base
    parameter, and a planar chain's physical fit absorbs it by a heavier link 2 with its centre
    of mass nearer the elbow — but its bodies are another decomposition."""
    from ftsm_fast import load_model
    from ftsm_fast.core.building import ensure_built

    truth = TRUTH.replace(Ir=3e-3)
    for k in range(3):
        _write_log(tmp_path / f"log{k}.csv.gz", k, truth)
    text = (EXAMPLE / "identify.toml").read_text()
    columns = text[text.index("[columns]"):]
    errors, bodies = {}, {}
    for coupled in (False, True):
        spec = tmp_path / f"spec_{coupled}.toml"
        spec.write_text("\n".join([
            f'model = "{EXAMPLE / "double_pendulum.urdf"}"',
            'data = ["log0.csv.gz", "log1.csv.gz", "log2.csv.gz"]',
            'fit = "physical"', 'friction_filter = "parallel"',
            'rotor_coupling = ["Joint2"]' if coupled else "", columns]))
        out = tmp_path / f"out_{coupled}"
        assert cli_main(["identify", str(spec), "--out", str(out)]) == 0
        report = json.loads((out / "report.json").read_text())
        assert min(report["pseudo_inertia_min_eigenvalue"]) > -1e-9
        structure = ensure_built(out / "description" / "double_pendulum_identified.toml",
                                 tmp_path / f"s_{coupled}", replace=True)
        errors[coupled], scale = _truth_rmse(out, structure, truth)
        bodies[coupled] = report["bodies"]["Joint2"]
    assert np.all(errors[True] < 0.06 * scale), errors
    assert errors[True] == pytest.approx(errors[False], rel=0.02)
    kappa = bodies[True]["rotor_coupling"]
    assert "rotor_coupling" not in bodies[False] and kappa != 0.0
    model = load_model(tmp_path / "out_True" / "model")
    assert model.params[model.param_names.index("rc2")] == pytest.approx(kappa, rel=1e-12)


def test_iv_is_no_worse_than_ols_on_the_truths_base_parameters(synthetic, tmp_path):
    """The IDIM-IV estimate sits as close to the truth's base parameters as OLS's (its
    instruments carry none of the velocity noise)."""
    values = {}
    for fit in ("ols", "iv"):
        spec = synthetic / f"b_{fit}.toml"
        spec.write_text((synthetic / "spec.toml").read_text().replace(
            'friction_filter = "parallel"', f'friction_filter = "parallel"\nfit = "{fit}"'))
        assert cli_main(["identify", str(spec), "--out", str(tmp_path / fit)]) == 0
        rep = json.loads((tmp_path / fit / "report.json").read_text())
        values[fit] = {b["name"]: b["value"] for b in rep["base"]}
    # the truth's B22 = I2 + gr² Ir: the chain's ixx2 + ia2 base pair
    b22 = TRUTH.I[1] + TRUTH.gr ** 2 * TRUTH.Ir
    err = {k: abs(v["ixx2"] + v["ia2"] - b22) / b22 for k, v in values.items()}
    assert err["iv"] <= err["ols"] + 0.005, err


def test_free_simulation_of_the_truth_follows_scipys_integration_of_dfkis_plant(tmp_path):
    """The truth's free simulation (our RK4 on its torque model) against SciPy's DOP853 on DFKI's
    own forward dynamics under the same held torques; a model 10 % off in m2 r2 drifts away."""
    dfki_package()
    from scipy.integrate import solve_ivp

    from ftsm_fast.testing.dfki import dfki_plant

    plant = dfki_plant(TRUTH, gear_ratio=TRUTH.gr)
    t = np.arange(0.0, 0.5 + 1e-9, 1 / RATE)
    tau = np.column_stack([0.3 * np.sin(7 * t), 0.2 * np.cos(5 * t)])
    x = np.array([0.4, -0.3, 0.0, 0.0])
    states = [x]
    for k in range(len(t) - 1):  # the torque held over each step, as freesim holds it
        sol = solve_ivp(lambda _, y, u=tau[k]: np.concatenate([y[2:], plant.forward_dynamics(
            y, u)]), (t[k], t[k + 1]), states[-1], method="DOP853", rtol=1e-11, atol=1e-12)
        states.append(sol.y[:, -1])
    states = np.array(states)

    def truth(q, qd, qdd):
        return dfki.plant_torque(TRUTH, q, qd, qdd)

    free = freesim.simulate(truth, t, states[:, :2], states[:, 2:], tau, 0.5)
    assert free.q.shape == (1, len(t), 2)
    # RK4 at 2 ms on the atan(100 q̇) friction (a stiff slope at q̇ = 0: h λ ≈ 0.6)
    error = np.max(np.abs(free.q[0] - states[:, :2]))
    assert error < 2e-4
    off = TRUTH.replace(r=(TRUTH.r[0], 1.1 * TRUTH.r[1]))
    drift = freesim.simulate(lambda q, qd, qdd: dfki.plant_torque(off, q, qd, qdd), t,
                             states[:, :2], states[:, 2:], tau, 0.5)
    assert np.max(np.abs(drift.q[0] - states[:, :2])) > 10 * error


def test_cv_picks_its_lowest_score_and_the_model_is_that_choices_fit(synthetic, tmp_path):
    out = tmp_path / "cv"
    assert cli_main(["identify", str(synthetic / "spec.toml"), "--cv", "--out", str(out)]) == 0
    cv = json.loads((out / "cv.json").read_text())
    scores = [c["score"] for c in cv["choices"]]
    assert len(scores) == 4 and cv["best"] == int(np.argmin(scores))
    assert len(cv["folds"]) == 3 and all(len(c["rmse"]) == 3 for c in cv["choices"])
    best = cv["choices"][cv["best"]]["choice"]
    report = json.loads((out / "report.json").read_text())
    assert report["cv"]["choice"] == best and report["cv"]["chosen_by_cv"]
    assert report["fit"] == best["fit"] and report["filter"]["cutoff_hz"] == best["cutoff_hz"]
    table = (out / "cv.md").read_text()
    assert table.count("\n| ") >= 4 and "Free simulation" in table


def test_the_dfki_parameter_file_of_a_model_gives_the_models_torques(tmp_path):
    """The lab's URDF (centres of mass on the links' lines) written as the lab's file: the lab's
    plant of it has the model's rigid-body torques (exactly once the URDF's elbow rotation
    -3.1416 is π: the published rounding tilts link 2 by 7e-6 rad), and the file reads back."""
    from ftsm_fast.core.building import ensure_built

    urdf = tmp_path / "double_pendulum.urdf"
    text = (EXAMPLE / "double_pendulum.urdf").read_text()
    assert text.count('rpy="-3.1416 0 0"') == 1
    urdf.write_text(text.replace('rpy="-3.1416 0 0"', 'rpy="-3.141592653589793 0 0"'))
    model = ensure_built(urdf, tmp_path / "built", replace=True)
    p = dfki.from_model(model, TRUTH)
    assert dfki.mapping_error(model, p) < 1e-10
    assert p.r == pytest.approx(TRUTH.r, rel=1e-9) and p.m == pytest.approx(TRUTH.m, rel=1e-12)
    back = read_parameters(dfki.write_parameters(p, tmp_path / "model_parameters.yml"))
    assert back.I == pytest.approx(p.I, rel=1e-15) and back.Ir == pytest.approx(p.Ir, rel=1e-15)


def test_dfki_plant_torque_inverts_dfkis_forward_dynamics():
    dfki_package()
    from ftsm_fast.testing.dfki import dfki_plant

    plant = dfki_plant(TRUTH, gear_ratio=TRUTH.gr)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, u = rng.normal(0, 1.5, 4), rng.normal(0, 2, 2)
        qdd = plant.forward_dynamics(x, u)
        qdd = np.asarray(qdd)[-2:]
        tau = dfki.plant_torque(TRUTH, x[None, :2], x[None, 2:], qdd[None])[0]
        assert tau == pytest.approx(u, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("table, message", [
    ('fit = ["ols", "lasso"]', "[cv] field 'fit' takes values from"),
    ("cutoff_hz = [-1.0]", "[cv]: field 'cutoff_hz' must be > 0"),
    ("offset = []", "[cv] field 'offset' must be a non-empty list"),
    ('groups = ["a", "b"]', "[cv] field 'groups' must name the group of each of the 3"),
    ('groups = ["a", "a", "a"]', "names one group"),
    ("folds = 3", "folds"),
])
def test_cv_spec_errors_name_the_field(synthetic, table, message):
    text = (synthetic / "spec.toml").read_text()
    head, rest = text.split("[cv]")
    spec = synthetic / "bad.toml"
    spec.write_text(head + "[cv]\n" + table + "\n[columns]" + rest.split("[columns]")[1])
    with pytest.raises(SpecError) as err:
        read_spec(spec)
    assert message in str(err.value)


def test_groups_leave_one_group_out(synthetic, tmp_path):
    """``[cv] groups`` (e.g. two designs): one fold per group, each leaving its logs out."""
    text = (synthetic / "spec.toml").read_text().replace(
        "[cv]", '[cv]\ngroups = ["a", "a", "b"]').replace(
        'cutoff_hz = [5.0, 8.0]', "cutoff_hz = [5.0]").replace(
        'fit = ["ols", "physical"]', 'fit = ["ols"]')
    spec = synthetic / "groups.toml"
    spec.write_text(text)
    out = tmp_path / "cv"
    assert cli_main(["identify", str(spec), "--cv", "--out", str(out)]) == 0
    cv = json.loads((out / "cv.json").read_text())
    assert cv["folds"] == [["log0.csv.gz", "log1.csv.gz"], ["log2.csv.gz"]]
    assert len(cv["choices"]) == 1 and len(cv["choices"][0]["rmse"]) == 2


@pytest.mark.parametrize("change, args, message", [
    ('data = ["log0.csv.gz"]', ["--cv"], "needs at least two"),
    ('coulomb_law = "stribeck"', [], "field 'coulomb_law' must be one of tanh, atan, sign"),
    ('rotor_coupling = ["Elbow"]', [], "field 'rotor_coupling' names joints"),
    ("", ["--compare", "dfki"], "the comparison with DFKI's identification needs"),
])
def test_what_cv_compare_and_coupling_refuse_is_one_line_naming_it(synthetic, tmp_path,
                                                                    monkeypatch, capsys,
                                                                    change, args, message):
    text = (synthetic / "spec.toml").read_text()
    if change.startswith("data"):
        text = text.replace('data = ["log0.csv.gz", "log1.csv.gz", "log2.csv.gz"]', change)
    elif change:
        text = change + "\n" + text
    else:  # DFKI's package missing
        import sys

        monkeypatch.setitem(sys.modules, "double_pendulum", None)
        monkeypatch.setitem(sys.modules, "double_pendulum.system_identification", None)
        monkeypatch.setitem(sys.modules, "double_pendulum.system_identification.dynamics", None)
    spec = synthetic / "refused.toml"
    spec.write_text(text)
    assert cli_main(["identify", str(spec), *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_run_without_cv_leaves_no_earlier_cv_table(synthetic, tmp_path):
    out = tmp_path / "out"
    spec = synthetic / "spec.toml"
    assert cli_main(["identify", str(spec), "--cv", "--out", str(out)]) == 0
    assert (out / "cv.md").exists() and (out / "model_parameters.yml").exists()
    plain = synthetic / "plain.toml"
    plain.write_text("\n".join(line for line in spec.read_text().splitlines()
                               if not line.startswith("dfki")))
    assert cli_main(["identify", str(plain), "--out", str(out)]) == 0
    assert not (out / "cv.md").exists() and not (out / "cv.json").exists()
    assert not (out / "model_parameters.yml").exists()
