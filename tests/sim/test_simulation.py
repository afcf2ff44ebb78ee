"""The sampled-data closed loop reproduces Section IV, against independent routes.

* Lemma 1's bound recomputed from the initial conditions equals the paper's 0.62 s / 0.51 s.
* The compiled loop equals a plain-Python loop (NumPy law 44 + SymPy dynamics + RK4).
* A1 and A2 track and converge within the bound; halving the RK4 step changes nothing visible.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ftsm_fast import load_model
from ftsm_fast.core.gains import gain_vector, named_gains
from ftsm_fast.core.scenarios import SCENARIOS, initial_manifold, lemma1_bound
from ftsm_fast.paper.reproduce import reproduce
from ftsm_fast.sim.experiments import run_scenario
from ftsm_fast.sim.metrics import measure
from ftsm_fast.sim.simulate import SimulationError
from tests.helpers.step_reference import reference_step, symbolic_dynamics


@pytest.mark.parametrize("name, paper_v3, paper_t", [("A1", 6.38, 0.62), ("A2", 3.3, 0.51)])
def test_lemma1_bound_matches_the_papers_numbers(name, paper_v3, paper_t):
    sigma0, delta0 = initial_manifold(SCENARIOS[name], (0, 1),
                                      named_gains(load_model("arm3"), "step"))
    v3 = 0.5 * sigma0 @ sigma0 + 0.5 * delta0 @ delta0
    # the paper rounds σ2(0) to two decimals before squaring: 6.38 (exact 6.391), 3.3 (3.313)
    assert v3 == pytest.approx(paper_v3, abs=0.02)
    assert lemma1_bound(sigma0, delta0, eps0=2.0, alpha1=2.9) == pytest.approx(paper_t, abs=0.005)


def python_loop(arm3_symbolic, model, sc, plant: str, nsteps: int, rate: float):
    """A slow, independent closed loop for the braked scenarios (paper or locked plant)."""
    dyn = symbolic_dynamics(arm3_symbolic, model.params)
    p = dict(zip(model.param_names, model.params, strict=True))
    dt = 1.0 / rate
    amp, omega, phase, offset = (np.array(c) for c in zip(*sc.ref, strict=True))
    q, qd = np.array(sc.q0, float), np.zeros(3)
    e0 = q[:2] - (amp * np.sin(phase) + offset)
    state = np.array([1.0, 1.0, 0.0, 0.0])
    gains = gain_vector(model, "step")

    def accel(q, qd, u, tau1):
        qd_used = np.array([qd[0], qd[1], 0.0])
        load = p["f_d"] * qd_used + p["f_s"] * np.sign(qd_used) + tau1
        B, nb = dyn(q, qd_used)
        if plant == "paper":
            qdd = np.linalg.solve(B, np.append(u, 0.0) - load - nb)
            return np.array([qdd[0], qdd[1], 0.0])
        qdd_a = np.linalg.solve(B[:2, :2], u - load[:2] - nb[:2])
        return np.array([qdd_a[0], qdd_a[1], 0.0])

    qs = []
    for k in range(nsteps):
        t = k * dt
        arg = omega * t + phase
        x = dict(t=t, q=q, qd=qd, state=state, q_ref=amp * np.sin(arg) + offset,
                 qd_ref=amp * omega * np.cos(arg), qdd_ref=-amp * omega**2 * np.sin(arg),
                 e0=e0, gains=gains, dt=dt)
        out = reference_step(dyn, model, x)
        qs.append(q.copy())
        state = out["state_next"]
        tau = [sc.tau[0] * np.cos(sc.tau[1] * s) + sc.tau[2] for s in (t, t + dt / 2, t + dt)]
        k1 = np.concatenate([qd, accel(q, qd, out["u"], tau[0])])
        y = np.concatenate([q, qd]) + dt / 2 * k1
        k2 = np.concatenate([y[3:], accel(y[:3], y[3:], out["u"], tau[1])])
        y = np.concatenate([q, qd]) + dt / 2 * k2
        k3 = np.concatenate([y[3:], accel(y[:3], y[3:], out["u"], tau[1])])
        y = np.concatenate([q, qd]) + dt * k3
        k4 = np.concatenate([y[3:], accel(y[:3], y[3:], out["u"], tau[2])])
        xn = np.concatenate([q, qd]) + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, qd = xn[:3], xn[3:]
    return np.array(qs)


@pytest.mark.parametrize("name, plant", [("A1", "paper"), ("A2", "paper"), ("A1", "locked")])
def test_compiled_loop_equals_independent_python_loop(arm3_symbolic, name, plant):
    run = run_scenario(name, plant=plant, duration=0.05)
    ref = python_loop(arm3_symbolic, run.model, SCENARIOS[name], plant, len(run.traj.t), 1e4)
    assert np.max(np.abs(run.traj.q - ref)) < 1e-9


@pytest.fixture(scope="module")
def paper_runs():
    return {name: run_scenario(name) for name in ("A1", "A2")}


@pytest.mark.parametrize("name", ["A1", "A2"])
def test_braked_scenarios_track_and_converge_within_lemma1(paper_runs, name):
    r = measure(paper_runs[name])
    assert max(r["rms_error"]) < 1e-4            # rad, second half of the run
    assert r["t_reach"] is not None
    assert r["t_reach"] <= r["t_bound"]           # Lemma 1 holds at 10 kHz on the paper's plant
    assert r["t_bound"] == pytest.approx(SCENARIOS[name].paper_t_bound, abs=0.005)


def test_halving_the_rk4_step_changes_the_trajectory_by_under_1e_8():
    a = run_scenario("A2", duration=1.0, substeps=1)
    b = run_scenario("A2", duration=1.0, substeps=2)
    assert np.max(np.abs(a.traj.q - b.traj.q)) < 1e-8


def test_implicit_discretisation_removes_chattering(paper_runs):
    implicit = measure(run_scenario("A1", switching="implicit"))
    sign = measure(paper_runs["A1"])
    assert sum(implicit["u_total_variation"]) < 1e-2 * sum(sign["u_total_variation"])
    assert max(implicit["sigma_rms_late"]) < 1e-2 * max(sign["sigma_rms_late"])


def test_locked_brake_breaks_the_papers_model_and_the_locked_model_fixes_it():
    """With a real brake the paper's M0 (block of B⁻¹) is wrong; B_aa is right."""
    wrong = measure(run_scenario("A1", plant="locked", controller="step"))
    right = measure(run_scenario("A1", plant="locked", controller="step_locked"))
    assert max(wrong["rms_error"]) > 0.1
    assert max(right["rms_error"]) < 1e-4


def test_case_b_does_not_track_with_two_torques_for_three_manifolds():
    r = measure(run_scenario("B", duration=4))
    assert r["t_reach"] is None and max(r["rms_error"]) > 0.1
    assert any("range(M')" in note for note in r["notes"])


def test_plant_mismatch_is_applied_to_the_plant_only():
    nominal = run_scenario("A1", duration=0.2)
    heavier = run_scenario("A1", duration=0.2, plant_scale={"m_l2": 1.2})
    assert np.max(np.abs(nominal.traj.q - heavier.traj.q)) > 1e-6
    assert np.array_equal(nominal.model.params, heavier.model.params)


def test_diverging_simulation_stops_with_a_clear_report():
    light = {k: 0.01 for k in ("m_l1", "I_l1", "I_m1", "m_l2", "I_l2", "I_m2", "m_l3", "I_l3",
                               "I_m3", "m_m2", "m_m3")}
    with pytest.raises(SimulationError, match=r"diverged at t = [0-9.]+ s: qd1"):
        run_scenario("A1", duration=1.0, plant_scale=light)


def test_unknown_scenario_lists_the_known_ones():
    proc = subprocess.run([sys.executable, "-m", "ftsm_fast", "simulate", "C"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "argument scenario: invalid choice: 'C'" in proc.stderr and "A2" in proc.stderr


def test_reproduce_writes_summary_and_figures(tmp_path):
    summary = reproduce(tmp_path, progress=lambda _: None, duration=1.0)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert set(data["scenarios"]) == {"A1", "A2", "B"}
    for r in data["scenarios"].values():
        for key in ("t_bound", "t_reach", "rms_error", "max_abs_u", "u_total_variation",
                    "settings"):
            assert key in r
        for fig in r["figures"]:
            assert (tmp_path / fig).stat().st_size > 10_000
    assert data["scenarios"]["B"]["t_bound"] is None
    assert summary["chattering"]["A1"]["implicit"]["t_reach"] is not None


def test_recording_every_kth_sample_keeps_exactly_those_samples_of_the_full_run():
    full = run_scenario("A1", duration=0.05)
    for every in (1, 7, 100):
        part = run_scenario("A1", duration=0.05, record_every=every)
        rows = -(-len(full.traj.t) // every)
        assert part.traj.q.shape == (rows, 3)
        for name in ("t", "q", "qd", "q_ref", "u", "diag", "state", "fault"):
            assert np.array_equal(getattr(part.traj, name), getattr(full.traj, name)[::every])
    with pytest.raises(ValueError, match="record_every = 0 must be an integer >= 1"):
        run_scenario("A1", duration=0.05, record_every=0)


def test_simulate_batch_gives_each_runs_metrics_in_parallel_and_flags_divergence():
    """Runs with other plant masses and start positions in one call: each row equals the metrics
    of the same run simulated alone; 1 thread and 2 threads give identical rows; a diverging run
    is a row with its flag (its second half never came: NaN RMS), not an exception."""
    import ftsm_fast
    from ftsm_fast.sim.metrics import measure

    arm = ftsm_fast.load_model("arm3")
    scale = [1.0, 1.2, 0.8, 1e-3]
    P = np.tile(arm.params, (4, 1))
    for k, name in enumerate(arm.param_names):
        if name.startswith(("m_l", "I_l", "m_m", "I_m")):
            P[:, k] *= scale
    q0 = np.tile([0.5, 0.0, 0.0], (4, 1))
    q0[1, 0] = 0.3
    res = ftsm_fast.simulate_batch("A1", plant_params=P, q0=q0, duration=0.5, threads=2)
    one = ftsm_fast.simulate_batch("A1", plant_params=P, q0=q0, duration=0.5, threads=1)
    for field in ("reason", "samples", "fault", "rms_error", "max_abs_u", "u_total_variation"):
        assert np.array_equal(getattr(res, field), getattr(one, field), equal_nan=True), field
    assert list(res.reason) == [1, 1, 1, 2] and res.diverged[3] and not res.faulted.any()
    assert np.isnan(res.rms_error[3]).all()
    inertial = [n for n in arm.param_names if n.startswith(("m_l", "I_l", "m_m", "I_m"))]
    for r in (0, 2):  # (run 1 starts elsewhere, which run_scenario cannot say)
        alone = run_scenario("A1", duration=0.5,
                             plant_scale={n: scale[r] for n in inertial} if r else None)
        m = measure(alone)
        assert np.allclose(res.rms_error[r], m["rms_error"], rtol=1e-12, atol=0)
        assert np.array_equal(res.max_abs_u[r], m["max_abs_u"])
        assert np.allclose(res.u_total_variation[r], m["u_total_variation"], rtol=1e-12)
    with pytest.raises(ValueError, match=r"plant_params\[0\]: field 'm_l1' must be > 0"):
        bad = P[:1].copy()
        bad[0, 2] = -1.0
        ftsm_fast.simulate_batch("A1", plant_params=bad, duration=0.1)


def test_every_entry_point_takes_a_loaded_model_as_well_as_a_name():
    """simulate_batch(..., model=arm) with arm = load_model(...) was refused; a Model is used as
    it is (its parameters are the controller's nominal ones), and gives what its name gives."""
    import ftsm_fast

    arm = ftsm_fast.load_model("arm3")
    by_name = ftsm_fast.simulate_batch("A1", runs=2, duration=0.1, model="arm3")
    by_object = ftsm_fast.simulate_batch("A1", runs=2, duration=0.1, model=arm)
    assert np.array_equal(by_name.rms_error, by_object.rms_error)
    one = run_scenario("A1", duration=0.1, model=arm)
    assert one.model is arm
    assert np.array_equal(one.traj.q, run_scenario("A1", duration=0.1).traj.q)
    heavy = ftsm_fast.load_model("arm3", params={"m_l3": 12.0})
    assert run_scenario("A1", duration=0.1, model=heavy).traj.q[-1, 0] != one.traj.q[-1, 0]


def test_the_public_api_is_exactly_what_the_docs_call_public():
    import re
    from pathlib import Path

    import ftsm_fast

    readme = (Path(__file__).resolve().parents[2] / "docs" / "getting_started.md").read_text()
    section = readme[readme.index("## Public API"):]
    section = section[:section.index("\n## ", 1)]
    documented = set(re.findall(r"^\* `ftsm_fast\.(\w+)", section, flags=re.M))
    assert documented == set(ftsm_fast.__all__)
    namespace: dict = {}
    exec("from ftsm_fast import *", namespace)
    assert {k for k in namespace if not k.startswith("__")} == documented
    assert callable(namespace["run_scenario"]) and callable(namespace["run_campaign"])


@pytest.mark.parametrize("seeds", [[0.5, 0.9], [True, False], ["1", "2"], [1, -1], [1, 2**32]])
def test_batch_seeds_must_be_integers_in_range(seeds):
    """seeds = [0.5, 0.9] once ran both runs with seed 0."""
    import ftsm_fast

    with pytest.raises(ValueError, match="seeds must"):
        ftsm_fast.simulate_batch("A1", runs=2, duration=0.05, seeds=seeds,
                                 realism={"noise_q": 1e-4})


def test_a_plant_whose_inertia_no_rigid_body_has_is_refused_by_run_and_body():
    import ftsm_fast

    panda = ftsm_fast.load_model("panda")
    rows = np.tile(panda.params, (2, 1))
    rows[1, panda.param_names.index("iyz1")] *= 30.0  # principal moment < 0
    with pytest.raises(ftsm_fast.SpecError, match=r"plant_params\[1\]: the inertia of body 1"
                                                  r" .* is not positive semidefinite"):
        ftsm_fast.simulate_batch("track", plant_params=rows, duration=0.05, model=panda)
    with pytest.raises(ftsm_fast.SpecError, match="plant_params: the inertia of body 1"):
        run_scenario("track", duration=0.05, model=panda, plant_params=rows[1])


def test_track_on_a_braked_model_runs_the_locked_plant_with_its_law_by_default():
    """A brake locks the joint: track's default on a braked model is the locked plant with the
    law of that plant (step_locked), as mujoco track; the paper's plant only on request."""
    from ftsm_fast.embed.mujoco_sim import default_controller, locked_joints

    run = run_scenario("track", duration=0.05)  # arm3: joint 3 braked
    assert (run.settings["plant"], run.settings["controller"]) == ("locked", "step_locked")
    assert default_controller(run.scenario) == "step_locked"
    assert locked_joints(run.model, run.scenario) == {2: 0.0}
    paper = run_scenario("track", duration=0.05, plant="paper")
    assert (paper.settings["plant"], paper.settings["controller"]) == ("paper", "step_implicit")
    chosen = run_scenario("track", duration=0.05, switching="sign")
    assert (chosen.settings["plant"], chosen.settings["controller"]) == ("locked", "step")
    free = run_scenario("track", duration=0.05, model="ur5")  # no passive joint: the robot
    assert (free.settings["plant"], free.settings["controller"]) == ("paper", "step_implicit")


def test_a_reference_file_of_the_scenarios_own_sines_gives_the_scenarios_run(tmp_path):
    """track from a CSV of its own reference at the loop's instants (DFKI's column names): the
    same run, sample for sample; between the file's samples the reference is linear."""
    sc_run = run_scenario("track", duration=0.3, rate=1000.0)
    t = np.arange(0, 301) * 1e-3
    qr, qdr, qddr = sc_run.scenario.reference(t)
    m = sc_run.model.m
    full = [np.zeros((len(t), m)) for _ in range(3)]
    for k, j in enumerate(sc_run.model.active):
        for f, part in zip(full, (qr, qdr, qddr), strict=True):
            f[:, j] = part[:, k]
    header = ["time"] + [f"{c}{i + 1}" for c in ("pos", "vel", "acc") for i in range(m)]
    path = tmp_path / "ref.csv"
    np.savetxt(path, np.column_stack([t, *full]), delimiter=",", header=",".join(header),
               comments="", fmt="%.17g")
    file_run = run_scenario("track", duration=0.3, rate=1000.0, reference=path,
                            q0=sc_run.scenario.q0, qd0=sc_run.scenario.qd0)  # (at rest)
    assert np.array_equal(file_run.traj.q_ref, sc_run.traj.q_ref)
    assert np.array_equal(file_run.traj.u, sc_run.traj.u)
    assert file_run.settings["reference"] == str(path)
    coarse = tmp_path / "coarse.csv"  # every 10th sample: linear in between
    np.savetxt(coarse, np.column_stack([t, *full])[::10], delimiter=",",
               header=",".join(header), comments="", fmt="%.17g")
    run = run_scenario("track", duration=0.3, rate=1000.0, reference=coarse)
    assert run.traj.qd[0].tolist() == full[1][0].tolist()  # starts on the reference's sample
    w = 0.5  # t = 15 ms lies halfway between the samples at 10 and 20 ms
    assert run.traj.q_ref[15] == pytest.approx(qr[10] + w * (qr[20] - qr[10]), abs=1e-15)


def test_an_initial_state_and_a_bad_reference_file(tmp_path, capsys):
    from ftsm_fast.__main__ import main

    run = run_scenario("track", duration=0.05, q0=[0.1, -0.2, 0.0], qd0=[0.5, 0.0, 0.0])
    assert run.traj.q[0].tolist() == [0.1, -0.2, 0.0] and run.traj.qd[0, 0] == 0.5
    assert run.settings["initial_state"]["qd"] == [0.5, 0.0, 0.0]
    bad = tmp_path / "bad.csv"
    bad.write_text("time,pos1,pos2,pos3,vel1,vel2\n0,0,0,0,0,0\n")
    assert main(["simulate", "track", "--reference", str(bad)]) == 2
    assert "no column vel3 or qd3" in capsys.readouterr().err
    assert main(["simulate", "track", "--q0", "0.1", "--duration", "0.05"]) == 2
    assert "--q0: 3 joint values" in capsys.readouterr().err


def test_a_reference_with_some_joints_accelerations_is_refused(tmp_path):
    from ftsm_fast.core.scenarios import read_reference
    from ftsm_fast.sim.metrics import measure

    path = tmp_path / "r.csv"
    path.write_text("time,pos1,pos2,vel1,vel2,acc1\n0,0,0,0,0,1\n1,0,0,0,0,1\n")
    with pytest.raises(ValueError, match="accelerations for some joints only"):
        read_reference(path, 2, (0, 1))
    path.write_text("time,pos1,q1,pos2,vel1,vel2\n0,0,0,0,0,1\n1,0,0,0,0,1\n")
    with pytest.raises(ValueError, match="both pos1 and q1"):
        read_reference(path, 2, (0, 1))
    run = run_scenario("track", duration=1.5, rate=1000.0, model="ur5",
                       reference=np.array([[0.0, *[0.0] * 18], [1.0, *[0.0] * 18]]))
    assert any("covers 0–1 s" in note for note in measure(run)["notes"])
