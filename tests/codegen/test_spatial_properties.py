"""Our own physics checks of every built spatial robot (no engine involved): B symmetric positive
definite, Ḃ − 2C skew-symmetric, C q̇ + g = n, energy conserved by the unforced dynamics, and the
controller of an arm with a failed, braked joint running fault-free on it."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.describe.descriptions import load_spec
from tests.helpers.spatial import (
    EXAMPLE_PUMA,
    EXAMPLE_WRIST,
    ROBOT_FILES,
    model_location,
    potential_energy,
    rk4,
)

ROBOTS = sorted(ROBOT_FILES) + ["ur5_failed_wrist", "puma560"]
EXAMPLE_FILES = {"ur5_failed_wrist": EXAMPLE_WRIST, "puma560": EXAMPLE_PUMA}


def _spec(robot: str):
    if robot in EXAMPLE_FILES:
        return load_spec(EXAMPLE_FILES[robot])
    path, tip = ROBOT_FILES[robot]
    return load_spec(path, name=robot, tip=tip)


@pytest.mark.parametrize("robot", ROBOTS)
def test_mass_matrix_is_spd_and_bdot_minus_2c_is_skew(robot, built_robots):
    from ftsm_fast import load_model

    model = load_model(model_location(robot, built_robots))
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, model.m), rng.uniform(-2, 2, model.m)
        B = model.mass_matrix(q)
        assert np.array_equal(B, B.T)
        assert np.linalg.eigvalsh(B).min() > 0
        Bdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        C = model.coriolis(q, qd)
        N = Bdot - 2 * C
        scale = np.abs(C).max()
        assert np.abs(N + N.T).max() < 1e-6 * scale  # central difference: O(h²) + rounding/h
        assert np.abs(N).max() > 1e-3 * scale  # (the test is not vacuous: N itself is not 0)
        n = model.bias(q, qd)
        assert np.allclose(C @ qd + model.gravity(q), n, rtol=0, atol=1e-12 * np.abs(n).max())


@pytest.mark.parametrize("robot", ROBOTS)
def test_unforced_motion_conserves_energy(robot, built_robots):
    """RK4 of q̈ = forward_dynamics(q, q̇, 0) over 1 s: T + U drifts by < 1e-8 of T(0) + |U(0)|
    (U from our own forward kinematics of the description, not from the kernels)."""
    from ftsm_fast import load_model

    model, spec = load_model(model_location(robot, built_robots)), _spec(robot)
    params = model.params
    zero = np.zeros(model.m)

    def energy(q, qd):
        return 0.5 * qd @ model.mass_matrix(q) @ qd + potential_energy(spec, q, params)

    def rate(x):
        q, qd = x[: model.m], x[model.m:]
        return np.concatenate([qd, model.forward_dynamics(q, qd, zero)])

    rng = np.random.default_rng(9)
    x = np.concatenate([rng.uniform(-1, 1, model.m), rng.uniform(-1, 1, model.m)])
    q0, qd0 = x[: model.m], x[model.m:]
    scale = 0.5 * qd0 @ model.mass_matrix(q0) @ qd0 + abs(potential_energy(spec, q0, params))
    dt, e0, drift = 5e-5, energy(q0, qd0), 0.0  # (the Kinova's wrist reaches 14 rad/s)
    for k in range(20000):
        x = rk4(rate, x, dt)
        if k % 10 == 9:
            drift = max(drift, abs(energy(x[: model.m], x[model.m:]) - e0))
    assert drift < 1e-8 * scale


def test_the_failed_wrist_ur5_steps_fault_free_with_the_braked_law(built_robots):
    """The example TOML's UR5 (wrist_2_joint passive, braked): five active joints, the braked
    controllers of the registry, and a step that runs without a fault on random states."""
    from ftsm_fast import load_model

    model = load_model(built_robots / "ur5_failed_wrist")
    assert (model.m, model.n, model.passive) == (6, 5, (4,))
    assert {"step", "step_locked", "baseline_ctc"} <= set(model.controllers)
    assert "step_free" in model.controllers  # law 58, for the brake released
    assert model.manifest["brake"] == [False, False, False, False, True, False]
    from ftsm_fast.core.gains import gain_vector

    step, gains = model.kernel("step"), gain_vector(model, "step")
    u, state_next, diag, fault = model.output_buffers("step")
    active = list(model.active)
    rng = np.random.default_rng(2)
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-1, 1, 6)
        step(0.01, q, qd, np.zeros(10), q[active] * 0.9, np.zeros(5), np.zeros(5),
             q[active] * 0.1, gains, model.params, 1e-3, u, state_next, diag, fault)
        assert fault[0] == 0 and np.isfinite(u).all() and np.abs(u).max() > 0


def test_the_failed_wrist_step_equals_law_44_in_numpy_on_pinocchios_dynamics(built_robots):
    """The generated step of the braked-wrist UR5 (Numba and CasADi) against the plain NumPy
    observer + law 44 of the tests, fed with Pinocchio's crba and nonLinearEffects of the
    example-robot-data file: an independent route from the URDF to u."""
    import pinocchio as pin

    from ftsm_fast import load_model
    from tests.helpers.spatial import UR5, pinocchio_model
    from tests.helpers.step_reference import random_step_inputs, reference_step
    from tests.helpers.steps import close, run_casadi_step, run_numba_step

    folder = built_robots / "ur5_failed_wrist"
    nb, ca = load_model(folder), load_model(folder, backend="casadi")
    pm = pinocchio_model(UR5, load_spec(EXAMPLE_WRIST))
    data = pm.createData()

    def dyn(q, qd):
        B = pin.crba(pm, data, q)
        return np.triu(B) + np.triu(B, 1).T, pin.nonLinearEffects(pm, data, q, qd).copy()

    rng = np.random.default_rng(13)
    for _ in range(20):
        x = random_step_inputs(rng, nb)
        ref = reference_step(dyn, nb, x)
        a, b = run_numba_step(nb, x), run_casadi_step(ca, x)
        assert a["fault"] == 0 and b["fault"][0] == 0
        for key in ("u", "state_next", "diag"):
            assert close(a[key], ref[key], 1e-9), key
            assert np.array_equal(a[key], b[key]), key
