"""DH descriptions against roboticstoolbox-python's own DH models (its inertia, Coriolis and
gravity functions): the PUMA 560 example file against ``models.DH.Puma560``, and random tables
with prismatic joints in both conventions against DHRobots built from the same numbers."""

from __future__ import annotations

import numpy as np
import pytest
import roboticstoolbox as rtb

from ftsm_fast.describe.descriptions import load_spec
from tests.helpers.spatial import EXAMPLE_PUMA, evaluator, random_inertia

TOL = 1e-10


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def _compare(spec, robot, rng, count=20):
    from codegen.spatial import derive_chain

    evaluate = evaluator(derive_chain(spec))
    for _ in range(count):
        q, qd = rng.uniform(-np.pi, np.pi, spec.m), rng.uniform(-2, 2, spec.m)
        B, n, g, C = evaluate(q, qd, spec.param_values)
        assert rel(B, robot.inertia(q)) < TOL
        assert rel(g, robot.gravload(q)) < TOL
        assert rel(C @ qd, robot.coriolis(q, qd) @ qd) < TOL
        assert rel(n, robot.coriolis(q, qd) @ qd + robot.gravload(q)) < TOL


def test_the_puma560_example_agrees_with_roboticstoolbox():
    spec = load_spec(EXAMPLE_PUMA)
    assert spec.m == 6 and [j.name for j in spec.joints][0] == "joint1"
    _compare(spec, rtb.models.DH.Puma560(), np.random.default_rng(1))


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_random_dh_tables_with_prismatic_joints_agree_with_roboticstoolbox(convention, tmp_path):
    rng = np.random.default_rng(4 if convention == "standard" else 5)
    kinds = ["revolute", "prismatic", "revolute", "revolute"]
    rows, links = [], []
    for kind in kinds:
        a, alpha, d, offset = rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi), \
            rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi)
        mass, com = rng.uniform(0.5, 3), rng.uniform(-0.2, 0.2, 3)
        inertia = random_inertia(rng, 0.05)
        I_m, k_r = rng.uniform(1e-5, 1e-3), rng.uniform(10, 100)
        six = [inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2],
               inertia[2, 2]]
        rows.append(f'[[dh]]\ntype = "{kind}"\na = {a!r}\nalpha = {alpha!r}\nd = {d!r}\n'
                    f'offset = {offset!r}\nmass = {mass!r}\ncom = {list(map(float, com))!r}\n'
                    f'inertia = {list(map(float, six))!r}\nI_m = {I_m!r}\nk_r = {k_r!r}\n')
        cls = {("standard", "revolute"): rtb.RevoluteDH, ("standard", "prismatic"):
               rtb.PrismaticDH, ("modified", "revolute"): rtb.RevoluteMDH,
               ("modified", "prismatic"): rtb.PrismaticMDH}[convention, kind]
        geometry = dict(a=a, alpha=alpha, offset=offset) | (
            {"d": d} if kind == "revolute" else {"theta": offset, "offset": d})
        links.append(cls(**geometry, m=mass, r=com, I=inertia, Jm=I_m, G=k_r))
    path = tmp_path / "table.toml"
    path.write_text(f'name = "table"\nconvention = "{convention}"\ng0 = 9.81\n' + "".join(rows))
    _compare(load_spec(path), rtb.DHRobot(links, gravity=[0, 0, -9.81]), rng)


def test_the_built_puma560_kernels_agree_with_roboticstoolbox(built_robots):
    """The same comparison through the whole pipeline: kernels generated from the DH file."""
    from ftsm_fast import load_model

    model, robot = load_model(built_robots / "puma560"), rtb.models.DH.Puma560()
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6)
        assert rel(model.mass_matrix(q), robot.inertia(q)) < TOL
        assert rel(model.gravity(q), robot.gravload(q)) < TOL
        assert rel(model.coriolis(q, qd) @ qd, robot.coriolis(q, qd) @ qd) < TOL


@pytest.mark.parametrize("change, message", [
    (('convention = "standard"', 'convention = "craig"'), "field 'convention' must be one of"),
    (('type = "revolute"', 'type = "spherical"'), r"row 1: field 'type' must be 'revolute'"),
    (("mass = 0.0", "mass = -1.0"), r"row 1: field 'mass' must be >= 0"),
    (("com = [0.0, 0.0, 0.0]", "com = [0.0, 0.0]"), r"row 1: field 'com' must be a list of 3"),
    (("I_m = 0.0002", "armature = 0.1\nI_m = 0.0002"), "give 'armature' or 'I_m' and 'k_r'"),
    (('g0 = 9.81', 'g0 = 9.81\npassive = ["joint7"]'), "'joint7' is not a joint of the chain"),
])
def test_dh_errors_name_the_row_and_field(tmp_path, change, message):
    from ftsm_fast.core.validation import SpecError

    text = EXAMPLE_PUMA.read_text().replace(change[0], change[1].replace("\\n", "\n"), 1)
    path = tmp_path / "puma.toml"
    path.write_text(text)
    with pytest.raises(SpecError, match=message):
        load_spec(path)
