"""Our generated step controls a MuJoCo model of the same arm (built from the same parameters):
MuJoCo's mass matrix equals ours, and tracking in MuJoCo matches our own simulator.

Stated tolerance: joint positions within 1e-5 rad over the run (MuJoCo holds f_s sgn(q̇) and τ1
over each step, we evaluate them at the RK4 stages), tracking RMS within 1e-6 rad."""

from __future__ import annotations

import numpy as np
import pytest

from ftsm_fast.core.validation import SpecError
from ftsm_fast.embed.mujoco_sim import compare, run_mujoco


@pytest.mark.parametrize("name, duration", [("A2", 2.0), ("B", 2.0)])
def test_mujoco_tracking_matches_our_simulator(name, duration):
    cmp = compare(name, duration)
    assert cmp["mass_matrix_max_rel_error"] < 1e-12
    assert cmp["max_abs_q_difference"] < 1e-5
    assert np.allclose(cmp["rms_error_mujoco"], cmp["rms_error_ours"], atol=1e-6)


def test_locked_brake_in_mujoco_tracks_with_the_locked_model_law():
    mj = run_mujoco("A2", duration=4.0)
    e = mj.q[mj.t >= 3.0][:, :2] - mj.q_ref[mj.t >= 3.0]
    assert np.max(np.abs(e)) < 5e-3          # GSMC transient e(0)e^(−2t) has nearly decayed
    assert np.all(mj.q[:, 2] == 1.0)         # q3 stays at q3(0) = 1 (reported by our loop)


def test_geared_rotors_are_refused_for_mujoco():
    from ftsm_fast import load_model
    from ftsm_fast.embed.mjcf import mujoco_xml

    model = load_model("arm3", params={"k_r2": 50.0})
    with pytest.raises(SpecError, match="k_r2"):
        mujoco_xml(3, model.param_names, model.params)


@pytest.mark.slow
def test_a_spatial_chain_in_mujoco_matches_our_simulator():
    """The UR5's MJCF written from its build manifest (geometry) and parameter vector: MuJoCo's
    mass matrix equals ours and scenario track in MuJoCo matches our simulator."""
    cmp = compare("track", 1.0, model="ur5")
    assert cmp["mass_matrix_max_rel_error"] < 1e-12
    assert cmp["max_abs_q_difference"] < 1e-9  # no friction, no load: the same RK4 plant
    assert np.allclose(cmp["rms_error_mujoco"], cmp["rms_error_ours"], rtol=1e-6)


def test_a_failed_braked_wrist_is_locked_in_mujoco_and_the_arm_still_tracks(built_robots):
    mj = run_mujoco("track", duration=2.0, model=built_robots / "ur5_failed_wrist")
    assert mj.mass_matrix_error < 1e-12
    assert np.all(mj.q[:, 4] == 0.0)  # wrist_2_joint holds home (MuJoCo has no joint there)
    late = mj.t >= 1.0
    assert np.max(np.abs(mj.q[late][:, [0, 1, 2, 3, 5]] - mj.q_ref[late])) < 1e-3


def test_rotation_to_quaternion_agrees_with_scipy_including_half_turns():
    from scipy.spatial.transform import Rotation

    from ftsm_fast.embed.mjcf import _quat

    rng = np.random.default_rng(0)
    half_turns = [np.array(R, float) for R in (
        [[0, -1, 0], [-1, 0, 0], [0, 0, -1]], [[-1, 0, 0], [0, -1, 0], [0, 0, 1]],
        [[1, 0, 0], [0, -1, 0], [0, 0, -1]], [[-1, 0, 0], [0, 1, 0], [0, 0, -1]])]
    for R in half_turns + [Rotation.random(random_state=rng).as_matrix() for _ in range(200)]:
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        ours = _quat(R)
        assert min(np.abs(ours - [w, x, y, z]).max(), np.abs(ours + [w, x, y, z]).max()) < 1e-12


def test_a_body_mujoco_cannot_hold_is_a_clear_error(built_robots):
    """The PUMA 560's link 1 has no published mass and only I_yy: MuJoCo refuses such a body,
    and so does our MJCF writer, naming it."""
    from ftsm_fast import load_model
    from ftsm_fast.embed.mjcf import chain_mujoco_xml

    model = load_model(built_robots / "puma560")
    with pytest.raises(SpecError, match="body 1 \\(joint 'joint1'\\) has m1 = 0.0"):
        chain_mujoco_xml(model.manifest, model.params)


@pytest.mark.parametrize("robot", ["ur5", "panda", "kinova"])
def test_the_mjcf_of_every_built_chain_has_our_mass_matrix(robot, built_robots):
    """The MJCF written from a chain's manifest, for robots whose joint frames include half
    turns (Kinova)."""
    import mujoco

    from ftsm_fast import load_model
    from ftsm_fast.embed.mjcf import chain_mujoco_xml

    model = load_model(robot if robot in ("ur5", "panda") else built_robots / robot)
    mj = mujoco.MjModel.from_xml_string(chain_mujoco_xml(model.manifest, model.params))
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, model.m)
        data.qpos[:] = q
        mujoco.mj_forward(mj, data)
        M = np.zeros((model.m, model.m))
        mujoco.mj_fullM(mj, data, M)
        B = model.mass_matrix(q)
        assert np.abs(M - B).max() < 1e-12 * np.abs(B).max()


def test_the_puma_560_runs_in_mujoco_with_every_change_to_its_bodies_reported(built_robots):
    """The documented PUMA 560 was refused ("body 1 has m1 = 0.0"). Its link 1 (mass 0, only
    the moment about its axis) gets a tiny mass on that axis and inertia perpendicular to it,
    which changes no term of B (checked here against the unchanged model); its link 3, which
    breaks the triangle inequality as published, gets the nearest inertia MuJoCo holds, reported
    with its effect on B. Both simulators run that arm and agree."""
    from ftsm_fast import load_model
    from ftsm_fast.embed.mjcf import mujoco_holdable

    puma = load_model(built_robots / "puma560")
    values, changes = mujoco_holdable(puma.manifest, puma.params)
    assert [(c["body"], c["exact"]) for c in changes] == [(1, True), (3, False)]
    assert "mass 0" in changes[0]["change"] and "triangle" in changes[1]["change"]
    names = puma.param_names
    body1 = {n: v for n, v in zip(names, values, strict=True) if n.endswith("1") and
             not n.endswith("11") and n not in ("g0", "f_s", "f_d")}
    only_body1 = load_model(puma.folder, params=body1)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, puma.m)
        B = puma.mass_matrix(q)
        assert np.max(np.abs(only_body1.mass_matrix(q) - B)) <= 1e-14 * np.max(np.abs(B))
    cmp = compare("track", 0.3, model=puma)
    assert cmp["mujoco_inertia_changes"] == changes
    assert 0.0 < cmp["mujoco_inertia_B_relative_change"] < 0.05
    assert cmp["mass_matrix_max_rel_error"] < 1e-12
    assert cmp["max_abs_q_difference"] < 1e-9
