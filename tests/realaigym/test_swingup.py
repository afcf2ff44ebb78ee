"""The swing-up: the tracker's law derived and generated, the trajectory and its TVLQR schedule,
the entry folder and the shipped entries."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from codegen import laws
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import Q1_OFFSET
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym import swingup as S
from ftsm_fast.realaigym.controllers import model_of, plant_kernels, raw_lumped
from ftsm_fast.realaigym.engine import Perturbations, advance
from ftsm_fast.realaigym.trajectory_file import CSV_COLUMNS


def test_tracker_law_substituted_back_gives_its_reaching_law():
    e = sp.Matrix(sp.symbols("e0:2", real=True))
    ed = sp.Matrix(sp.symbols("ed0:2", real=True))
    Kq = sp.Matrix(sp.symbols("kq0:2", real=True))
    Kv = sp.Matrix(sp.symbols("kv0:2", real=True))
    f, b, D, qdd = (sp.Matrix(sp.symbols(f"{x}0:2", real=True)) for x in ("f", "b", "D", "r"))
    k1, gp = sp.symbols("k1 gamma_p", positive=True)
    reach = sp.Symbol("reach", real=True)
    p, pd = (Kq.T * e)[0], (Kq.T * ed)[0]
    u = laws.tracker_u(p, pd, Kv, f, b, D, qdd, reach, {"k1": k1, "gamma_p": gp})
    qdd_closed = f + b * u + D  # q̈ = f + b u + D with D̂ = D
    sigma_dot = laws.coupled_surface_dot(p, pd, (Kv.T * (qdd_closed - qdd))[0], k1, gp)
    assert sp.simplify(sigma_dot - reach) == 0


def _numpy_tracker(model, q, qd, z, qr, qdr, qddr, k, u_ref, phase, fr, g, params, dt):
    """The law from the mass matrix and bias kernels with NumPy's solve (not the IR's LDLᵀ)."""
    B, n = np.zeros(4), np.zeros(2)
    model.kernels.mass_matrix(q, params, B)
    model.kernels.bias(q, qd, params, n)
    B = B.reshape(2, 2)
    f = -np.linalg.solve(B, n + fr[:2] * qd + fr[2:] * np.arctan(100 * qd))
    a = model.active[0]
    b = np.linalg.solve(B, np.eye(2)[a])
    e, ed = q - qr, qd - qdr
    p, v, pd = k[:2] @ e, k[2:] @ ed, k[:2] @ ed
    sigma = p + g["k1"] * abs(p) ** g["gamma_p"] * np.sign(p) + v
    delta = z - qd
    Dhat = g["observer"] * (-g["obs_eps0"] * delta
                            - g["obs_eps1"] * np.clip(delta / g["obs_width"], -1, 1))
    reach = -g["eps0"] * sigma - g["alpha1"] * np.clip(sigma / g["width"], -1, 1)
    lin = (1 + g["k1"] * g["gamma_p"] * abs(p) ** (g["gamma_p"] - 1)) * pd
    w = {0: 0.0, 1: phase, 2: 1.0}[int(g["feedback"])]
    u_smc = (reach - lin - k[2:] @ (f + Dhat - qddr)) / ((1 - w) * (k[2:] @ b) + w)
    u = (1 - w) * u_smc + w * (u_ref - k @ np.r_[e, ed])
    return u, z + dt * (Dhat + f + b * u), sigma


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
@pytest.mark.parametrize("backend", ["numba", "casadi"])
@pytest.mark.parametrize("feedback", [0, 1, 2])
def test_generated_tracker_is_the_law_at_random_inputs(robot, backend, feedback, rng):
    from ftsm_fast.core.gains import gain_vector

    model = model_of(robot)
    entry = model.trackers["track_nftsm"]
    g = {"eps0": 7.0, "alpha1": 0.8, "width": 0.2, "k1": 0.3, "gamma_p": 1.5,
         "observer": 1.0, "obs_eps0": 15.0, "obs_eps1": 0.4, "obs_width": 0.3,
         "feedback": float(feedback)}
    gv = gain_vector(model, "track_nftsm", g)
    params = np.array(model.params)
    fn = model.casadi_function("track_nftsm") if backend == "casadi" else None
    checked = 0
    for _ in range(20):
        q, qd, z, qr, qdr, qddr = (rng.uniform(-2, 2, 2) for _ in range(6))
        k = rng.uniform(-3, 3, 4)
        u_ref, phase, fr = rng.uniform(-1, 1, 1), rng.uniform(0, 1, 1), rng.uniform(0, 0.2, 4)
        want_u, want_z, want_sigma = _numpy_tracker(model, q, qd, z, qr, qdr, qddr, k,
                                                    u_ref[0], phase[0], fr, g, params, 0.002)
        if backend == "numba":
            u, zn, diag, fault = np.zeros(1), np.zeros(2), np.zeros(entry.diag_size), \
                np.zeros(1, np.int64)
            model.kernels.track_nftsm(0.1, q, qd, z, qr, qdr, qddr, k, u_ref, phase, fr, gv,
                                      params, 0.002, u, zn, diag, fault)
            if fault[0] == 2:  # K_v·b <= 0 at this draw: refused, as it must be
                continue
            assert fault[0] == 0
        else:
            out = fn(0.1, q, qd, z, qr, qdr, qddr, k, u_ref, phase, fr, gv, params, 0.002)
            u, zn, diag = (np.array(x).ravel() for x in out[:3])
            if int(np.array(out[3]).ravel()[0]) == 2:
                continue
        np.testing.assert_allclose(u[0], want_u, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(zn, want_z, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(diag[0], want_sigma, rtol=1e-9, atol=1e-12)
        checked += 1
    assert checked >= 5


@pytest.fixture(scope="module")
def pendubot_swingup():
    model = model_of("pendubot")
    plant = P.leaderboard_plant("pendubot")
    design = S.Design(duration=4.0)
    times, states, torques, stats = S.optimize(model, plant, design)
    return model, plant, design, times, states, torques, stats


def test_swingup_goes_from_hanging_to_upright_inside_its_torque_bound(pendubot_swingup):
    model, plant, design, times, states, torques, stats = pendubot_swingup
    assert stats["return_status"] == "Solve_Succeeded"
    np.testing.assert_allclose(states[0], P.X0, atol=1e-9)
    np.testing.assert_allclose(states[-1], P.GOAL, atol=1e-6)
    assert np.abs(torques).max() <= design.torque_fraction * P.TORQUE_LIMIT + 1e-9
    assert times[-1] == pytest.approx(design.duration)


def test_swingup_is_a_solution_of_the_protocols_plant(pendubot_swingup):
    """Each dense sample is the engine's own RK4 step (not CasADi's) of the one before."""
    model, plant, design, times, states, torques, _ = pendubot_swingup
    from ftsm_fast.realaigym.benchmark import plant_setup

    setup = plant_setup(model, plant)
    N = times.size - 1
    pert = Perturbations(0, np.zeros(4), np.zeros(2), 1.0, np.zeros((N, 10)), np.zeros((N, 2)))
    out = np.zeros((N + 1, 4))
    tq = np.zeros((N, 2))
    scratch = np.zeros((9, 4))
    worst = 0.0
    for k in range(N):
        out[k] = states[k]
        advance(k, np.array([torques[k], 0.0]), plant_kernels(model), setup,
                pert._replace(response=1.0), P.DT, out, tq, scratch)
        worst = max(worst, np.abs(out[k + 1] - states[k + 1]).max())
    assert worst < 1e-6


def test_tvlqr_ends_on_the_upright_lqr_of_the_exactly_discretised_plant(pendubot_swingup):
    """The last row: the LQR of the continuous linearisation (finite differences of the
    Numba kernel, not CasADi's Jacobian) discretised exactly (zero-order hold)."""
    from scipy import linalg, signal

    model, plant, design, times, states, torques, _ = pendubot_swingup
    K = S.tvlqr(model, plant, states, torques, design)
    lumped = raw_lumped(model, plant.replace(gr=P.PLANT_GEAR_RATIO))
    x0 = np.array(P.GOAL)

    def xdot(x, u):
        acc = np.zeros(2)
        model.kernels.forward_dynamics_lumped(np.array([x[0] + Q1_OFFSET, x[1]]), x[2:].copy(),
                                              np.array([u, 0.0]), lumped, acc)
        return np.r_[x[2:], acc]
    h = 1e-6
    A = np.column_stack([(xdot(x0 + h * e, 0) - xdot(x0 - h * e, 0)) / (2 * h)
                         for e in np.eye(4)])
    B = ((xdot(x0, h) - xdot(x0, -h)) / (2 * h))[:, None]
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), P.DT, "zoh")
    Q, R = np.diag(design.Q) * P.DT, np.array([[design.R * P.DT]])
    Sd = linalg.solve_discrete_are(Ad, Bd, Q, R)
    want = np.linalg.solve(R + Bd.T @ Sd @ Bd, Bd.T @ Sd @ Ad).ravel()
    np.testing.assert_allclose(K[-1], want, rtol=1e-4)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_shipped_entry_swings_up_the_nominal_plant(robot):
    from dataclasses import asdict

    from ftsm_fast.realaigym.benchmark import Settings, run_cases

    e = S.read_entry("ftsm", robot)
    s = Settings(robot, e.tracker, "tracker", e.gains, e.trajectory, e.params, (P.NOMINAL,), 0)
    (row,) = run_cases(asdict(s), [asdict(c) for c in P.cases(s.plant(), (P.NOMINAL,), 0)])
    assert row["success"] and row["fault"] == 0


def test_read_entry_names_the_folder_and_field(tmp_path):
    with pytest.raises(SpecError, match="cannot read .*entry.toml.*swingup pendubot"):
        S.read_entry(str(tmp_path), "pendubot")
    (tmp_path / "entry.toml").write_text('robot = "acrobot"\ntracker = "track_nftsm"\n'
                                         'trajectory = "trajectory.csv"\n')
    with pytest.raises(SpecError, match="robot = 'acrobot', not 'pendubot'"):
        S.read_entry(str(tmp_path), "pendubot")
    (tmp_path / "entry.toml").write_text('robot = "pendubot"\n')
    with pytest.raises(SpecError, match="field 'tracker' missing"):
        S.read_entry(str(tmp_path), "pendubot")


def test_swingup_command_writes_an_entry_the_benchmark_scores(tmp_path):
    run = [sys.executable, "-m", "ftsm_fast"]
    entry = tmp_path / "entry"
    done = subprocess.run(run + ["swingup", "acrobot", "--duration", "4", "--out", str(entry)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    header = (entry / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    out = tmp_path / "results"
    done = subprocess.run(run + ["realaigym", "acrobot", "--entry", str(entry), "--criteria",
                                 "nominal", "--workers", "0", "--out", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "nominal: success True" in done.stdout
    bad = subprocess.run(run + ["realaigym", "acrobot", "--entry", str(entry), "--controller",
                                "step_free", "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode != 0 and "--entry sets the controller, trajectory" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_swingup_on_a_set_with_friction_and_motor_inertia_swings_up_its_nominal_plant(tmp_path):
    """DFKI's model 1.0 as identified (Ir, b, cf kept; the leaderboard zeroes them): its own
    trajectory, rows and checked gains swing up its nominal plant, where the drift without the
    friction terms failed."""
    from ftsm_fast.realaigym.protocol import NOMINAL_FILE

    run = [sys.executable, "-m", "ftsm_fast"]
    entry = tmp_path / "entry"
    done = subprocess.run(run + ["swingup", "pendubot", "--params", str(NOMINAL_FILE), "--out",
                                 str(entry)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "checked on this plant" in done.stdout
    e = S.read_entry(str(entry), "pendubot")
    assert e.params is not None and e.params.endswith("model_parameters.yml")
    from dataclasses import asdict

    from ftsm_fast.realaigym.benchmark import Settings, run_cases

    s = Settings("pendubot", e.tracker, "tracker", e.gains, e.trajectory, e.params,
                 (P.NOMINAL,), 0)
    assert s.plant().cf != (0.0, 0.0)
    (row,) = run_cases(asdict(s), [asdict(c) for c in P.cases(s.plant(), (P.NOMINAL,), 0)])
    assert row["success"]
