"""Identification on the real logs of the DFKI double pendulum (examples/identification): the
physical fit is feasible (every pseudo-inertia ⪰ 0) where the unconstrained one is not a robot,
the model it writes loads with the estimates as its defaults and its inverse dynamics is the fit's
Y π, cross-validated torques are predicted better than by the lab's own model_2.0; the spec's
errors name the field; ``Model.inverse_dynamics`` holds batches and the description's friction;
``excite`` keeps its limits and beats a random start."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.__main__ import main as cli_main
from ftsm_fast.core.standard import random_states
from ftsm_fast.core.validation import SpecError
from ftsm_fast.identify import fit as fits
from ftsm_fast.identify.spec import read_spec
from tests.helpers.dfki import dfki

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/identification/double_pendulum"
SPEC = EXAMPLE / "identify.toml"
sys.path.insert(0, str(EXAMPLE))
import compare  # noqa: E402  (the example's comparison with the lab's model)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """compare.py's run (cross-validated, DFKI's refits: the lab's package): the
    identification into a folder, and its comparison numbers."""
    dfki()
    out = tmp_path_factory.mktemp("identified")
    numbers = compare.comparison(out, cv=False)  # the spec's choices: the committed CV's pick
    return out / "identified", numbers  # identify's own folder: model/, report.json


@pytest.fixture(scope="module")
def split_fit(tmp_path_factory):
    """The physical fit of the first four logs, the last two held out, the Coulomb columns
    filtered in parallel, the tanh law, no rotor coupling (the tests of the flags and of the
    excitation were measured on it)."""
    from ftsm_fast.identify.pipeline import identify

    folder = tmp_path_factory.mktemp("split")
    identify(_spec(folder, friction_filter='"parallel"', rotor_coupling="[]",
                   coulomb_law='"tanh"'), folder / "out")
    return folder / "out"


def test_physical_fit_of_the_pendulum_is_a_robot(identified):
    out, _ = identified
    report = json.loads((out / "report.json").read_text())
    names = tuple(report["standard"])
    pi = np.array([report["standard"][n] for n in names])
    scale = max(abs(report["standard"]["m1"]), abs(report["standard"]["m2"]))
    assert fits.pseudo_inertia_eigenvalues(names, pi, 2).min() >= -1e-9 * scale
    assert all(b["armature"] >= 0 and b["damping"] >= 0 and b["friction"] >= 0
               for b in report["bodies"].values())


def test_identified_model_loads_with_the_estimates_and_its_inverse_dynamics_is_y_pi(identified):
    out, _ = identified
    report = json.loads((out / "report.json").read_text())
    model = load_model(out / "model")
    for i, body in enumerate(report["bodies"].values(), start=1):
        p = dict(zip(model.param_names, model.params, strict=True))
        assert p[f"m{i}"] == pytest.approx(body["mass"], rel=1e-12)
        assert [p[f"c{a}{i}"] for a in "xyz"] == pytest.approx(body["com"], rel=1e-12, abs=1e-15)
        assert p[f"ia{i}"] == pytest.approx(body["armature"], rel=1e-12, abs=1e-15)
        assert model.friction["viscous"][i - 1] == pytest.approx(body["damping"], rel=1e-12)
        assert model.friction["coulomb"][i - 1] == pytest.approx(body["friction"], rel=1e-12)
    names = model.manifest["regressor"]["standard"]
    pi = np.array([report["standard"].get(n, 0.0) for n in names])
    s = random_states(2, 20, seed=4)
    tau = model.inverse_dynamics(s["q"], s["qd"], s["qdd"])
    Y = model.regressor(s["q"], s["qd"], s["qdd"])
    assert np.allclose(tau, Y @ pi, rtol=1e-9, atol=1e-9)


def test_cross_validated_torques_are_predicted_better_than_by_the_labs_model(identified):
    _, c = identified
    ours, theirs = np.array(c["ours"]["mean"]), np.array(c["dfki"]["mean"])
    assert np.all(ours <= theirs), (ours, theirs)


def test_committed_comparison_is_what_compare_py_computes_here(identified):
    docs = Path(__file__).resolve().parents[2] / "docs/identification"
    committed = json.loads((docs / "comparison.json").read_text())
    _, fresh = identified  # the same numbers on this machine, to the rounding of the fits
    for who, rtol in (("ours", 1e-3), ("dfki_refit", 1e-3), ("dfki", 1e-6)):
        assert np.allclose(fresh[who]["mean"], committed[who]["mean"], rtol=rtol), who
    # the spec holds what the committed cross-validation chose, so its own choice is the pick —
    # its rotor coupling aside, whose twin ties to the solver's tolerance (κ adds no base
    # parameter)
    from ftsm_fast.identify.crossval import own_choice

    cv = json.loads((docs / "cv.json").read_text())
    own, pick = own_choice(read_spec(SPEC)), cv["choices"][cv["best"]]["choice"]
    assert pick == committed["choice"]
    assert {k: v for k, v in own.items() if k != "rotor_coupling"} == \
        {k: v for k, v in pick.items() if k != "rotor_coupling"}
    twin = next(c for c in cv["choices"] if c["choice"] == {**pick, "rotor_coupling": True})
    assert twin["score"] == pytest.approx(cv["choices"][cv["best"]]["score"], rel=1e-4)


def test_unconstrained_fit_of_the_pendulum_is_not_a_robot_and_builds_no_model(tmp_path):
    """OLS on the base parameters (the Coulomb columns filtered in parallel), each change put on
    the parameter it is named after: the data give joint 1 a negative viscous friction, which
    the description refuses, naming it."""
    spec = tmp_path / "ols.toml"
    text = _spec_text().replace('fit = "physical"', 'fit = "ols"').replace(
        'friction_filter = "plain"', 'friction_filter = "parallel"')
    spec.write_text(text)
    assert cli_main(["identify", str(spec), "--out", str(tmp_path / "out")]) == 0
    report = json.loads((tmp_path / "out/report.json").read_text())
    assert report["model"] is None and "[joint.Joint1]: field 'damping' must be >= 0" in \
        report["no_model"]
    assert not (tmp_path / "out/model").exists()


def _spec_text() -> str:
    """The example's spec with absolute paths, the first four logs fitted and the last two held
    out (``validate``), as the tests of a held-out split need it."""
    text = SPEC.read_text()
    start = text.index("data = [")
    end = text.index("]", start) + 1
    logs = sorted(p.name for p in (EXAMPLE / "data").glob("*.csv.gz"))
    listed = [", ".join(f'"data/{n}"' for n in part) for part in (logs[:4], logs[4:])]
    text = text[:start] + f"data = [{listed[0]}]\nvalidate = [{listed[1]}]" + text[end:]
    return text.replace('"data/', f'"{EXAMPLE}/data/').replace(
        '"double_pendulum.urdf"', f'"{EXAMPLE}/double_pendulum.urdf"').replace(
        '"dfki_model_2.0.yml"', f'"{EXAMPLE}/dfki_model_2.0.yml"')


def _spec(tmp_path, **changes) -> Path:
    text = _spec_text()
    lines = {k: v for k, v in (line.split(" = ", 1) for line in text.splitlines()
                               if " = " in line and not line.startswith("#"))}
    for key, value in changes.items():
        if key in lines:
            text = text.replace(f"{key} = {lines[key]}", f"{key} = {value}")
        else:
            text = f"{key} = {value}\n" + text
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("changes, message", [
    ({"fit": '"lasso"'}, "field 'fit' must be one of ols, wls, iv, physical"),
    ({"typo": "1"}, "unknown field 'typo'"),
    ({"model": '"robot.xml"'}, "field 'model' must name a URDF, a robot TOML or a planar"),
    ({"validate": '["missing.csv"]'}, "field 'validate': no file 'missing.csv'"),
    ({"friction": '["viscous", "stribeck"]'}, "field 'friction' must be a list"),
    ({"q": '["pos_meas1"]'}, "names 1 columns, the model has 2 joints"),
    ({"tau": '["tau_meas1", "torque2"]'}, "no column 'torque2'"),
    ({"q": '["pos_meas1", "pos_meas1"]'}, "maps column 'pos_meas1' twice"),
    ({"tau": '["pos_meas1", "pos_meas2"]'}, "maps column 'pos_meas1' twice .'q' and 'tau'"),
    ({"validate": f'["{EXAMPLE}/data/20230629-143339.csv.gz"]'}, "which 'data' fits"),
])
def test_spec_errors_name_the_field(tmp_path, changes, message):
    with pytest.raises(SpecError, match=message.replace("(", r"\(")):
        from ftsm_fast.identify.pipeline import identify

        identify(_spec(tmp_path, **changes), tmp_path / "out")


def test_cut_off_above_nyquist_is_refused(tmp_path):
    path = _spec(tmp_path)
    path.write_text(path.read_text() + "\n[filter]\ncutoff_hz = 300.0\n")
    from ftsm_fast.identify.pipeline import identify

    with pytest.raises(SpecError, match=r"cutoff_hz = 300 is not below the Nyquist frequency"
                                        r" .* of 20230629-143339"):
        identify(path, tmp_path / "out")
    assert read_spec(path).filter["cutoff_hz"] == 300.0


def _atan_law(qd):
    """DFKI's Coulomb shape, which the pendulum's spec chooses: (2/π) atan(100 q̇)."""
    return 2 / np.pi * np.arctan(100 * np.asarray(qd))


def test_inverse_dynamics_takes_batches_and_includes_the_descriptions_friction(identified):
    out, _ = identified
    model = load_model(out / "model")
    assert model.friction["law"] == "atan"
    s = random_states(2, 6, seed=9)
    batch = model.inverse_dynamics(s["q"], s["qd"], s["qdd"])
    assert batch.shape == (6, 2)
    fr = model.friction
    for k in range(6):
        one = model.inverse_dynamics(s["q"][k], s["qd"][k], s["qdd"][k])
        assert one.shape == (2,) and np.array_equal(one, batch[k])
        rigid = model.mass_matrix(s["q"][k]) @ s["qdd"][k] + model.bias(s["q"][k], s["qd"][k])
        friction = fr["viscous"] * s["qd"][k] + fr["coulomb"] * _atan_law(s["qd"][k])
        assert np.allclose(one, rigid + friction, rtol=1e-13, atol=1e-13)
        assert np.any(np.abs(friction) > 1e-3)
    with pytest.raises(ValueError, match=r"qd must have shape \(2,\) or \(N, 2\)"):
        model.inverse_dynamics(s["q"], s["qd"][:3], s["qdd"])


def test_pinocchio_reads_the_same_friction_and_torques(split_fit):
    """An identified model's URDF copy + TOML (the split fit: no rotor coupling, which
    Pinocchio has not; the tanh law), read by Pinocchio (its own parser) with the TOML's bodies
    written in: rnea + friction = our inverse dynamics."""
    import pinocchio as pin

    out = split_fit
    model = load_model(out / "model")
    assert model.friction["law"] == "tanh"
    urdf = next((out / "description").glob("*.urdf"))
    pm = pin.buildModelFromUrdf(str(urdf))
    data = pm.createData()
    p = dict(zip(model.param_names, model.params, strict=True))
    for i in (1, 2):
        inertia = np.array([[p[f"ixx{i}"], p[f"ixy{i}"], p[f"ixz{i}"]],
                            [p[f"ixy{i}"], p[f"iyy{i}"], p[f"iyz{i}"]],
                            [p[f"ixz{i}"], p[f"iyz{i}"], p[f"izz{i}"]]])
        pm.inertias[i] = pin.Inertia(p[f"m{i}"], np.array([p[f"c{a}{i}"] for a in "xyz"]),
                                     inertia)
        pm.armature[i - 1] = p[f"ia{i}"]
    s = random_states(2, 5, seed=10)
    fr = model.friction
    for k in range(5):
        ref = pin.rnea(pm, data, s["q"][k], s["qd"][k], s["qdd"][k]) \
            + fr["viscous"] * s["qd"][k] + fr["coulomb"] * np.tanh(s["qd"][k] / fr["vc"])
        assert np.allclose(model.inverse_dynamics(s["q"][k], s["qd"][k], s["qdd"][k]), ref,
                           rtol=1e-10, atol=1e-10)
    # the structure URDF's <dynamics> as Pinocchio reads it is what our reader recorded
    structure = pin.buildModelFromUrdf(str(EXAMPLE / "double_pendulum.urdf"))
    from ftsm_fast.describe.urdf import load_urdf

    ours = load_urdf(EXAMPLE / "double_pendulum.urdf")
    assert [j.damping for j in ours.joints] == pytest.approx(list(structure.damping))
    assert [j.friction for j in ours.joints] == pytest.approx(list(structure.friction))


def test_excitation_keeps_its_limits_and_beats_a_random_start(identified, tmp_path):
    out, _ = identified
    csv = tmp_path / "traj.csv"
    assert cli_main(["excite", str(out / "model"), "--out", str(csv), "--duration", "8",
                         "--harmonics", "3", "--limits", "1.0", "2.0", "6.0"]) == 0
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    q, qd, qdd = table[:, 1:3], table[:, 3:5], table[:, 5:7]
    assert np.abs(q).max() <= 1.0 + 1e-6 and np.abs(qd).max() <= 2.0 + 1e-6
    assert np.abs(qdd).max() <= 6.0 + 1e-6
    # a finite Fourier series with a period of the duration: differentiating q gives q̇; it
    # starts at rest at q0 (the middle of the pendulum's ±π limits)
    t = table[:, 0]
    assert np.allclose(np.gradient(q, t, axis=0)[5:-5], qd[5:-5], atol=2e-3)
    assert np.allclose(table[0, 1:], 0.0, atol=1e-9)
    from ftsm_fast.identify.excite import excite, fourier

    model = load_model(out / "model")
    exc = excite(model, duration=8.0, harmonics=3, limits=(1.0, 2.0, 6.0))
    # against the best of 20 random series within the same bounds
    rng = np.random.default_rng(0)
    tt = np.linspace(0, 8.0, 60, endpoint=False)
    best = np.inf
    for _ in range(20):
        coeff = rng.uniform(-1, 1, (2, 2, 3))
        q, qd, qdd = fourier(coeff, np.zeros(2), tt, 2 * np.pi / 8.0)
        shrink = max(np.abs(q).max() / 1.0, np.abs(qd).max() / 2.0, np.abs(qdd).max() / 6.0)
        W = model.regressor(*fourier(coeff / shrink, np.zeros(2), tt, 2 * np.pi / 8.0),
                            base=True).reshape(120, -1)
        best = min(best, np.linalg.cond(W / np.linalg.norm(W, axis=0)))
    assert exc.cond < best


def test_planar_arm_identified_from_its_logs_has_its_base_parameters_and_its_torques(tmp_path):
    """The paper's arm family: arm3 (geared rotors) with other masses, inertias, rotors and
    friction makes the logs (its own inverse dynamics: the regressor is checked against it in
    tests/codegen/test_regressor.py); arm3.toml's nominal values are the structure. The physical fit
    finds the truth's base parameters, the planar TOML it writes builds, and that model's
    torques are the fit's Y π (each rotor made one rotor, τ unchanged)."""
    from ftsm_fast.core.standard import standard_values
    from ftsm_fast.describe.descriptions import ROBOTS_DIR
    from ftsm_fast.identify.excite import fourier
    from ftsm_fast.identify.fit import regrouping
    from ftsm_fast.identify.pipeline import identify

    rng = np.random.default_rng(21)
    truth = load_model("arm3")
    for name in truth.param_names:
        if name[:-1] in ("m_l", "I_l", "m_m", "I_m", "l", "k_r"):
            truth.params[truth.param_names.index(name)] *= rng.uniform(0.6, 1.6)
    fv, fc = rng.uniform(0.5, 2.0, 3), rng.uniform(0.5, 2.0, 3)
    t = np.arange(0.0, 20.0, 0.002)
    q, qd, qdd = fourier(rng.uniform(-0.4, 0.4, (3, 2, 5)), np.zeros(3), t, 2 * np.pi / 20.0)
    tau = truth.inverse_dynamics(q, qd, qdd) + fv * qd + fc * np.tanh(qd / 0.01)
    header = "time," + ",".join(f"{k}{i}" for k in ("q", "qd", "tau") for i in (1, 2, 3))
    np.savetxt(tmp_path / "log.csv", np.column_stack([t, q, qd, tau]), delimiter=",",
               header=header, comments="", fmt="%.17g")
    cols = "".join(f'{k} = ["{k}1", "{k}2", "{k}3"]\n' for k in ("q", "qd", "tau"))
    (tmp_path / "spec.toml").write_text(
        f'model = "{ROBOTS_DIR / "arm3.toml"}"\ndata = ["log.csv"]\nname = "arm3_identified"\n'
        f'[columns]\ntime = "time"\n{cols}')
    report = identify(tmp_path / "spec.toml", tmp_path / "out")
    model = load_model(tmp_path / "out/model")
    names = model.manifest["regressor"]["standard"]
    pi = np.array([report["standard"][n] for n in names])
    K = regrouping(model)
    pi_true = standard_values("planar", truth.param_names, truth.params, {"fv": fv, "fc": fc})
    beta, beta_true = K @ pi, K @ pi_true
    assert np.all(np.abs(beta - beta_true) <= 0.01 * np.abs(beta_true)), (beta, beta_true)
    assert min(report["pseudo_inertia_min_eigenvalue"]) >= -1e-9
    s = random_states(3, 10, seed=6)
    Y = model.regressor(s["q"], s["qd"], s["qdd"])
    assert np.allclose(model.inverse_dynamics(s["q"], s["qd"], s["qdd"]), Y @ pi,
                       rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("rows, message", [
    (0, "0 rows of data; a log needs at least 20"),
    (30, "data row 3: nan is not a finite number"),
    (-30, "does not increase at data row 3"),
])
def test_bad_logs_are_refused_naming_the_file_and_row(tmp_path, rows, message):
    from ftsm_fast.identify.pipeline import identify

    n = abs(rows)
    table = np.column_stack([np.arange(n) * 0.002, np.zeros((n, 6))])
    if rows > 0:
        table[2, 3] = np.nan
    if rows < 0:
        table[2, 0] = table[1, 0]
    header = "time,pos_meas1,pos_meas2,vel_meas1,vel_meas2,tau_meas1,tau_meas2"
    np.savetxt(tmp_path / "bad.csv", table, delimiter=",", header=header, comments="")
    path = tmp_path / "spec.toml"
    path.write_text(f'model = "{EXAMPLE}/double_pendulum.urdf"\ndata = ["bad.csv"]\n'
                    + SPEC.read_text()[SPEC.read_text().index("[columns]"):])
    with pytest.raises(SpecError, match=message):
        identify(path, tmp_path / "out")


@pytest.mark.parametrize("table, message", [
    ("order = 11", "field 'order' must be a whole number from 1 to 10"),
    ("decimate = 0", "field 'decimate' must be > 0"),
])
def test_filter_fields_out_of_range_are_refused(tmp_path, table, message):
    path = _spec(tmp_path)
    path.write_text(path.read_text() + f"\n[filter]\n{table}\n")
    with pytest.raises(SpecError, match=message):
        read_spec(path)


def test_a_trim_of_zero_is_a_pre_trimmed_log_and_time_is_one_column(tmp_path):
    path = _spec(tmp_path)
    path.write_text(path.read_text() + "\n[filter]\ntrim_s = 0.0\n")
    assert read_spec(path).filter["trim_s"] == 0.0
    path.write_text(path.read_text().replace('time = "time"', 'time = ["time", "pos_meas1"]'))
    with pytest.raises(SpecError, match="field 'time' must be one column name"):
        read_spec(path)


# -- hardening: nothing escapes --out, nothing not ours is deleted, no log is read ambiguously,
# -- one bad sample does not move the model, the report scores the written model
def _copied_logs(tmp_path, edit=None) -> Path:
    """The example's spec with its logs copied into ``tmp_path/data`` (``edit(name, rows)``
    may change a log's text rows, header first) and its URDF referenced absolutely."""
    import gzip

    (tmp_path / "data").mkdir(exist_ok=True)
    for path in sorted((EXAMPLE / "data").glob("*.csv.gz")):
        rows = gzip.decompress(path.read_bytes()).decode().splitlines()
        if edit is not None:
            rows = edit(path.name, rows)
        (tmp_path / "data" / path.name).write_bytes(gzip.compress("\n".join(rows).encode()))
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.read_text().replace(
        '"double_pendulum.urdf"', f'"{EXAMPLE}/double_pendulum.urdf"').replace(
        '"dfki_model_2.0.yml"', f'"{EXAMPLE}/dfki_model_2.0.yml"').replace(
        'friction_filter = "plain"', 'friction_filter = "parallel"'))
    return spec


@pytest.mark.parametrize("name", ["/tmp/escaped_settings", "../../x", "a/b"])
def test_a_spec_name_that_is_a_path_is_refused_before_anything_is_written(tmp_path, name,
                                                                          capsys):
    spec = _spec(tmp_path, name=f'"{tmp_path / name if name.startswith("/") else name}"')
    out = tmp_path / "deep/er/out"
    assert cli_main(["identify", str(spec), "--out", str(out)]) == 2
    assert "field 'name'" in capsys.readouterr().err
    # (the command line checks that --out can be written: an empty folder)
    assert not any(out.iterdir()) and [p.name for p in tmp_path.rglob("*.toml")] == ["spec.toml"]


def test_identify_never_deletes_a_folder_it_did_not_write(tmp_path, capsys):
    mine = tmp_path / "model"
    mine.mkdir()
    (mine / "arm.step").write_text("a CAD export")
    assert cli_main(["identify", str(_spec(tmp_path)), "--out", str(tmp_path)]) == 2
    assert "holds files no ftsm-fast command wrote" in capsys.readouterr().err
    assert (mine / "arm.step").read_text() == "a CAD export"
    out = tmp_path / "ours"  # a folder the command made is its own: a rerun replaces it
    for _ in range(2):
        assert cli_main(["identify", str(_spec(tmp_path)), "--out", str(out)]) == 0
    assert (out / "model" / "manifest.json").is_file()


def test_build_never_replaces_a_folder_that_holds_no_model(tmp_path):
    from codegen.build import build

    (tmp_path / "arm3").mkdir()
    (tmp_path / "arm3" / "notes.txt").write_text("mine")
    with pytest.raises(SpecError, match="holds no built model"):
        build("arm3", tmp_path, replace=True)
    assert (tmp_path / "arm3" / "notes.txt").read_text() == "mine"


def test_a_mapped_column_twice_in_a_header_is_refused_naming_it(tmp_path):
    from ftsm_fast.identify.pipeline import identify

    def doubled(name, rows):  # a zeroed tau_meas1 first, the real one after it
        header = rows[0].split(",")
        k = header.index("tau_meas1")
        return [rows[0] + ",tau_meas1"] + [",".join(r.split(",")[:k] + ["0"]
                                                    + r.split(",")[k + 1:]) + ","
                                           + r.split(",")[k] for r in rows[1:]]
    with pytest.raises(SpecError, match=r"column 'tau_meas1' \(mapped in \[columns\] 'tau'\)"
                                        r" appears 2 times in the header"):
        identify(_copied_logs(tmp_path, doubled), tmp_path / "out")


@pytest.mark.parametrize("damage, message", [
    (lambda b: b[:len(b) // 2], "a truncated gzip file"),
    (lambda b: b"time,pos_meas1\n0,0\n", "unreadable"),
])
def test_an_unreadable_log_is_one_line_and_exit_2(tmp_path, capsys, damage, message):
    spec = _copied_logs(tmp_path)
    log = tmp_path / "data/20230629-143339.csv.gz"
    log.write_bytes(damage(log.read_bytes()))
    assert cli_main(["identify", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {log}: {message}") and "Traceback" not in err


def test_a_latin1_byte_in_a_column_the_spec_does_not_map_is_read(tmp_path):
    from ftsm_fast.identify.logs import read_log
    from ftsm_fast.identify.spec import read_spec

    spec = read_spec(_copied_logs(tmp_path))
    log = tmp_path / "data/20230629-143339.csv.gz"
    import gzip

    text = gzip.decompress(log.read_bytes())
    header, rest = text.split(b"\n", 1)
    log.write_bytes(gzip.compress(header + b",Temperatur \xb0C\n" + rest.replace(b"\n", b",1\n")))
    assert read_log(log, spec.columns, 2)["tau"].shape[1] == 2


def test_one_glitched_torque_sample_does_not_move_the_model(tmp_path):
    """A single 1e6 N m torque cell (effort limit 10) among 4,998 rows, and a spike of 3 N m
    inside the limit on joint 2: masked on the raw samples before the filter, reported, and
    the estimates within 10 % of the clean log's (unmasked, the filter smears the spike over
    about a second and doubles link 1's first moment)."""
    from ftsm_fast.identify.pipeline import identify

    def glitched(name, rows):
        if name != "20230629-143339.csv.gz":
            return rows
        header = rows[0].split(",")
        for row, column, value in ((2000, "tau_meas1", "1e6"), (3000, "tau_meas2", "3.0")):
            cells = rows[row].split(",")
            cells[header.index(column)] = value
            rows[row] = ",".join(cells)
        return rows
    clean = identify(_copied_logs(tmp_path / "clean" if (tmp_path / "clean").mkdir() is None
                                  else None), tmp_path / "clean/out")
    dirty = identify(_copied_logs(tmp_path / "dirty" if (tmp_path / "dirty").mkdir() is None
                                  else None, glitched), tmp_path / "dirty/out")
    assert clean["samples"]["masked"]["glitch"] == 0
    assert dirty["samples"]["masked"]["glitch"] > 0
    for key in ("mz1", "mz2", "ixx1", "ixx2", "fc1", "fc2"):
        a, b = clean["standard"][key], dirty["standard"][key]
        assert abs(b - a) <= 0.1 * abs(a), (key, a, b)


def test_too_many_glitches_refuse_the_log_saying_why(tmp_path):
    from ftsm_fast.identify.pipeline import identify

    def spiky(name, rows):  # a 1e6 cell every 100 rows: every kept sample is near one
        header = rows[0].split(",")
        k = header.index("tau_meas2")
        for row in range(1, len(rows), 100):
            cells = rows[row].split(",")
            cells[k] = "1e6"
            rows[row] = ",".join(cells)
        return rows
    with pytest.raises(SpecError, match=r"samples masked \(\d+ glitch, 0 saturation\), more"
                                        r" than \[filter\] max_masked = 0.25"):
        identify(_copied_logs(tmp_path, spiky), tmp_path / "out")


def test_the_report_scores_the_written_model_when_friction_is_left_out(tmp_path):
    """friction = []: the model keeps the URDF's friction, so the report's held-out RMSE is
    that of the written model (its own inverse dynamics on the held-out samples), not of the
    fit's columns alone."""
    from ftsm_fast.identify.logs import load_samples
    from ftsm_fast.identify.pipeline import identify
    from ftsm_fast.identify.spec import read_spec

    spec_path = _spec(tmp_path, friction="[]")
    report = identify(spec_path, tmp_path / "out")
    spec = read_spec(spec_path)
    model = load_model(tmp_path / "out/model")
    held = load_samples(spec.validate, spec, 2)
    tau = model.inverse_dynamics(held.q, held.qd, held.qdd)
    rmse = np.sqrt(np.mean((tau - held.tau) ** 2, axis=0))
    assert np.allclose(report["metrics"]["validate"]["rmse"], rmse, rtol=0.05), rmse


def test_excitation_keeps_the_urdfs_velocity_and_effort_limits(split_fit, tmp_path):
    """--limits above the URDF's (velocity 20 rad/s, effort 10 N m): the URDF's bind; the margins
    say how much of each is used."""
    from ftsm_fast.identify.excite import excite

    out = split_fit
    model = load_model(out / "model")
    exc = excite(model, duration=1.0, harmonics=3, limits=(3.0, 50.0, 400.0), starts=1)
    assert np.abs(exc.qd).max() <= 20.0 + 1e-9
    tau = model.inverse_dynamics(exc.q, exc.qd, exc.qdd)
    assert np.abs(tau).max() <= 10.0 + 1e-9
    assert max(exc.margins["effort"]) > 0.9  # the effort binds (before: not a limit at all)
    assert all(x <= 1.0 + 1e-9 for kind in exc.margins.values() for x in kind if x is not None)


def test_excitation_holds_a_passive_joint_and_bounds_its_size_before_any_work(capsys):
    from ftsm_fast.identify.excite import excite

    arm = load_model("arm3")  # joint 3 passive (braked): no actuator plays its trajectory
    exc = excite(arm, duration=4.0, harmonics=2, starts=1, points=30)
    assert np.ptp(exc.q[:, 2]) == 0.0 and np.ptp(exc.q[:, 0]) > 0.1
    # its parameters the held joint hides are counted, the condition number is of the rest
    # (before: 1.9e300, the optimiser blind)
    assert exc.unexcited >= 1 and exc.cond < 1e6
    assert cli_main(["excite", "panda", "--duration", "3600", "--rate", "100000", "--out",
                         "unused.csv"]) == 2
    assert "3.6e+08 samples, more than 1e+07" in capsys.readouterr().err


def test_the_report_flags_what_the_data_could_not_tell(split_fit):
    """Joint 1's viscous friction is pushed to 0 (below 1e-6: the solver's residue) and its
    armature (no rotor on the base joint's side that the logs excite) likewise: at bound, not
    estimates; a base parameter whose std exceeds its value is not identifiable."""
    from ftsm_fast.identify import report as identify_report

    out = split_fit
    report = json.loads((out / "report.json").read_text())
    assert report["flags"]["fv1"] == "at bound" and report["flags"]["ia1"] == "at bound"
    assert "fc1" not in report["flags"] and "ia2" not in report["flags"]
    base = {b["name"]: b for b in report["base"]}
    assert base["fv1"]["flag"] == "at bound" and base["mz1"]["flag"] is None
    row = next(line for line in (out / "report.md").read_text().splitlines()
               if line.startswith("| fv1 |"))
    assert row.endswith("| at bound |") and 0 <= float(row.split("|")[2]) < 1e-6

    class _Result:  # one base parameter with std twice its value
        kind, beta, beta_std = "ols", np.array([1.0, 2.0]), np.array([0.1, 4.0])

    class _Problem:
        base, names, prior = [0, 1], ("m1", "mx1"), np.ones(2)
    assert identify_report.flags(_Problem(), _Result(), np.ones(2)) == \
        {"mx1": "not identifiable"}


def test_a_burst_of_glitches_beyond_the_velocity_limit_is_masked(tmp_path):
    """Eight samples of 50 rad/s (the URDF's limit is 20): longer than the running median's
    half-window, so only the limit catches them; masked, not fitted."""
    from ftsm_fast.identify.pipeline import identify

    def burst(name, rows):
        if name != "20230629-143339.csv.gz":
            return rows
        k = rows[0].split(",").index("vel_meas1")
        for row in range(2000, 2008):
            cells = rows[row].split(",")
            cells[k] = "50.0"
            rows[row] = ",".join(cells)
        return rows
    report = identify(_copied_logs(tmp_path, burst), tmp_path / "out")
    assert report["samples"]["masked"]["glitch"] > 0
    assert report["metrics"]["fit"]["r2"][0] > 0.8


@pytest.mark.parametrize("table, message", [
    ("cutoff_hz = 0.01", None),  # a mask wider than the log: no crash, nothing to mask here
    ("decimate = 10000", "no sample is left after trimming"),
])
def test_extreme_filter_settings_end_in_a_result_or_a_clear_error(tmp_path, table, message):
    from ftsm_fast.identify.pipeline import identify

    path = _spec(tmp_path)
    path.write_text(path.read_text() + f"\n[filter]\n{table}\n")
    if message is None:
        identify(path, tmp_path / "out")
    else:
        with pytest.raises(SpecError, match=message):
            identify(path, tmp_path / "out")


def test_a_report_with_an_unidentifiable_parameter_is_valid_json_and_flags_it():
    from ftsm_fast.core.outputs import finite_json, json_text

    text = json_text(finite_json({"std": float("nan"), "x": [1.0, float("inf")]}),
                     allow_nan=False)
    assert json.loads(text) == {"std": None, "x": [1.0, None]}
    from ftsm_fast.identify import report as identify_report

    class _Result:
        kind, beta, beta_std = "ols", np.array([1.0]), np.array([np.nan])

    class _Problem:
        base, names, prior = [0], ("ixx1",), np.ones(1)
    assert identify_report.flags(_Problem(), _Result(), np.ones(1)) == \
        {"ixx1": "not identifiable"}
