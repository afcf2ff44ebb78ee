"""Spatial chains from real robot files (example-robot-data) agree with Pinocchio, which parses
the same URDF with its own reader (urdfdom), and with MuJoCo's URDF importer.

The UR5, the Panda (tip panda_hand; Pinocchio's reduced model with the fingers locked) and the
Kinova arm (three continuous joints: (cos, sin) coordinates in Pinocchio) are built through the
whole pipeline once per test session; every other serial chain in the package is compared
through the symbolic derivation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.descriptions import load_spec
from tests.helpers.spatial import (
    KINOVA,
    PANDA,
    ROBOT_FILES,
    ROBOTS,
    UR5,
    model_location,
    pinocchio_model,
    pinocchio_q,
    random_inertial_params,
    set_pinocchio_params,
)

TOL = 1e-10


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def _states(rng, m, count=20):
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, m), rng.uniform(-2.0, 2.0, m), rng.uniform(-20, 20, m)


@pytest.mark.parametrize("robot", sorted(ROBOT_FILES))
def test_built_kernels_agree_with_pinocchio_at_random_states_and_parameters(robot, built_robots):
    from ftsm_fast import load_model

    path, tip = ROBOT_FILES[robot]
    spec = load_spec(path, name=robot, tip=tip)
    model = load_model(model_location(robot, built_robots))
    pm = pinocchio_model(path, spec)
    rng = np.random.default_rng(7)
    for trial, (q, qd, tau) in enumerate(_states(rng, spec.m)):
        if trial >= 10:  # the second half with other masses, inertias and armatures
            params = random_inertial_params(rng, spec)
            model.params[:] = params
            set_pinocchio_params(pm, spec, params)
        data = pm.createData()
        qp = pinocchio_q(pm, q)
        B = pin.crba(pm, data, qp)
        B = np.triu(B) + np.triu(B, 1).T
        assert rel(model.mass_matrix(q), B) < TOL
        assert rel(model.mass_matrix_inv(q), np.linalg.inv(B)) < 1e-9  # cond(B) ~ 1e3
        assert rel(model.bias(q, qd), pin.nonLinearEffects(pm, data, qp, qd)) < TOL
        assert rel(model.gravity(q), pin.computeGeneralizedGravity(pm, data, qp)) < TOL
        assert rel(model.forward_dynamics(q, qd, tau), pin.aba(pm, data, qp, qd, tau)) < 1e-9
        # Newton–Euler with q̈ (our kernel: friction not included) against Pinocchio's rnea
        qdd, ours = np.sin(3 * q + 1.0), np.empty(spec.m)
        model.kernels.inverse_dynamics(q, qd, qdd, model.params, ours)
        assert rel(ours, pin.rnea(pm, data, qp, qd, qdd)) < TOL


def test_lumped_bodies_equal_pinocchios_joint_inertias():
    """Our URDF reader's lumping of fixed links (Panda: link8, hand and the locked fingers) gives
    the inertia Pinocchio attaches to each joint."""
    for path, tip in ((UR5, None), (PANDA, "panda_hand"), (KINOVA, None)):
        spec = load_spec(path, tip=tip)
        pm = pinocchio_model(path, spec)
        for i, joint in enumerate(spec.joints):
            inertia = pm.inertias[i + 1]
            assert joint.body.mass == pytest.approx(inertia.mass, rel=1e-12)
            assert np.allclose(joint.body.com, inertia.lever, rtol=1e-10, atol=1e-12)
            assert np.allclose(joint.body.inertia, inertia.inertia, rtol=1e-9, atol=1e-12)


def _serial_chains():
    out = []
    for path in sorted(ROBOTS.rglob("*.urdf")):
        try:
            load_spec(path)
        except SpecError:
            continue
        out.append(path)
    return out


def _dynamics(spec) -> tuple:
    """What a chain's kernels are made of: its joints' kinds, axes and frames, its parameters
    and its passive, braked and coupled joints (not its name, limits or continuity)."""
    return (tuple((j.kind, j.axis, j.rotation, j.translation) for j in spec.joints),
            spec.param_names, spec.param_values, spec.passive, spec.brakes, spec.coupled,
            spec.coulomb_law)


@pytest.mark.slow
def test_every_serial_chain_in_example_robot_data_builds_and_agrees_with_pinocchio(tmp_path):
    """Every URDF of the package that our reader accepts as a chain (no --tip: 21 in 6.0.0, UR3
    to z1 and the Talos arm), built with the documented entry point and loaded with the CasADi
    backend: B, n, g, aba against crba, nonLinearEffects, computeGeneralizedGravity and aba, and
    C q̇ + g = n (Christoffel symbols of B against Newton–Euler). Files whose chains have the
    same dynamics (the same joints, frames and parameters: they differ in joint limits, or a
    continuous joint for a revolute one) share one build, the first of them; each file is still
    checked against Pinocchio's model of that file."""
    from codegen.build import build_many
    from ftsm_fast import load_model

    chains = _serial_chains()
    assert len(chains) >= 21
    built: dict[tuple, str] = {}  # the chain's dynamics → the model built for it
    for k, path in enumerate(chains):
        built.setdefault(_dynamics(load_spec(path)), f"robot{k}")
    assert len(built) >= 17  # 4 pairs in 6.0.0: ur3, ur5, ur10 joint-limited; double_pendulum
    for _ in build_many([(chains[int(name[5:])], {"name": name}) for name in built.values()],
                        tmp_path):  # one build per core
        pass
    rng = np.random.default_rng(3)
    for path in chains:
        spec = load_spec(path)
        model = load_model(tmp_path / built[_dynamics(spec)], backend="casadi")
        pm = pinocchio_model(path, spec)
        data = pm.createData()
        where = path.relative_to(ROBOTS)
        for q, qd, tau in _states(rng, spec.m, count=5):
            qp = pinocchio_q(pm, q)
            Bp = pin.crba(pm, data, qp)
            Bp = np.triu(Bp) + np.triu(Bp, 1).T
            n = model.bias(q, qd)
            assert rel(model.mass_matrix(q), Bp) < TOL, where
            assert rel(n, pin.nonLinearEffects(pm, data, qp, qd)) < TOL, where
            assert rel(model.gravity(q), pin.computeGeneralizedGravity(pm, data, qp)) < TOL, where
            assert rel(model.forward_dynamics(q, qd, tau), pin.aba(pm, data, qp, qd, tau)) \
                < 1e-9, where
            assert rel(model.coriolis(q, qd) @ qd + model.gravity(q), n) < TOL, where


def test_every_urdf_in_example_robot_data_is_read_or_refused_with_a_named_reason():
    """No URDF of the package crashes the reader: each is a chain or a SpecError naming it."""
    for path in sorted(ROBOTS.rglob("*.urdf")):
        try:
            load_spec(path)
        except SpecError as exc:
            assert str(path) in str(exc)


def test_ur5_mass_matrix_agrees_with_mujocos_urdf_import():
    import xml.etree.ElementTree as ET

    import mujoco

    from ftsm_fast import load_model

    tree = ET.parse(UR5).getroot()
    for link in tree.findall("link"):  # meshes are not needed: geometry is discarded
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    ET.SubElement(ET.SubElement(tree, "mujoco"), "compiler", discardvisual="true",
                  fusestatic="false")
    mj = mujoco.MjModel.from_xml_string(ET.tostring(tree, encoding="unicode"))
    data = mujoco.MjData(mj)
    assert [mj.joint(i).name for i in range(mj.njnt)] == [j.name for j in load_spec(UR5).joints]
    model = load_model("ur5")
    rng = np.random.default_rng(11)
    for q, _, _ in _states(rng, 6):
        data.qpos[:] = q
        mujoco.mj_forward(mj, data)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(mj, data, M)
        assert rel(model.mass_matrix(q), M) < TOL
