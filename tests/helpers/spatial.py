"""Helpers of the spatial-chain tests: robot files from example-robot-data, the Pinocchio model of
the same file, a plain numeric evaluation of a symbolic derivation, and our own forward kinematics
for the potential energy."""

from __future__ import annotations

import math
from importlib import metadata
from pathlib import Path

import numpy as np
import sympy as sp

from ftsm_fast.core.parameters import BODY_FIELDS

#: Entries per body in the flattened parameter vector.
K = len(BODY_FIELDS)

#: The robot files of the example-robot-data wheel (a test dependency; never downloaded here).
ROBOTS = Path(metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots"))
UR5 = ROBOTS / "ur_description/urdf/ur5_robot.urdf"
PANDA = ROBOTS / "panda_description/urdf/panda.urdf"
KINOVA = ROBOTS / "kinova_description/robots/kinova.urdf"  # three continuous joints
#: Robot → (the example-robot-data URDF that Pinocchio reads, tip link). ur5 and panda are
#: built-in models (generated/, from the embedded copies of these files); the others are built
#: once per session by the ``built_robots`` fixture.
ROBOT_FILES = {"ur5": (UR5, None), "panda": (PANDA, "panda_hand"), "kinova": (KINOVA, None)}
BUILTIN = ("ur5", "panda")
#: The robot TOML of docs/own_robot.md: the UR5 with wrist_2_joint passive and braked.
EXAMPLES = Path(__file__).resolve().parents[2] / "examples/robots"
EXAMPLE_WRIST = EXAMPLES / "ur5_failed_wrist.toml"
#: The PUMA 560 as a standard DH table with its classic dynamic parameters.
EXAMPLE_PUMA = EXAMPLES / "puma560.toml"


def model_location(robot: str, built_robots: Path) -> str | Path:
    """What ``load_model`` takes for a robot of the tests: a built-in name or a built folder."""
    return robot if robot in BUILTIN else built_robots / robot


def pinocchio_model(path: Path, spec):
    """Pinocchio's model of the URDF, reduced to ``spec``'s chain (other joints locked at 0)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(path))
    keep = {j.name for j in spec.joints}
    locked = [model.getJointId(n) for n in list(model.names)[1:] if n not in keep]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    assert [n for n in list(model.names)[1:]] == [j.name for j in spec.joints]
    return model


def pinocchio_q(model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of joint angles q: (cos, sin) for a continuous joint."""
    out = []
    for joint, qi in zip(list(model.joints)[1:], q, strict=True):
        out += [math.cos(qi), math.sin(qi)] if joint.nq == 2 else [qi]
    return np.array(out)


def set_pinocchio_params(model, spec, params: np.ndarray) -> None:
    """Write our flattened inertial parameters (and armature) into Pinocchio's model."""
    import pinocchio as pin

    for i in range(spec.m):
        mass, cx, cy, cz, ixx, ixy, ixz, iyy, iyz, izz, ia = params[K * i: K * (i + 1)]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        model.inertias[i + 1] = pin.Inertia(mass, np.array([cx, cy, cz]), inertia)
        model.armature[model.joints[i + 1].idx_v] = ia
    model.gravity.linear = np.array([0.0, 0.0, -params[K * spec.m]])


def evaluator(dyn):
    """A NumPy function (q, qd, params) → (B, n, g, C) of a symbolic :class:`Dynamics`: every
    named intermediate is evaluated in order (plain Python floats; no code generation of ours)."""
    args = list(dyn.q) + list(dyn.qd) + list(dyn.params)
    lines = ["def f(" + ", ".join(map(str, args)) + "):"]
    for sym, expr in dyn.defs:
        lines.append(f"    {sym} = {sp.pycode(expr, fully_qualified_modules=True)}")
    outs = [dyn.B, dyn.bias, dyn.g, dyn.C]
    lines.append("    return " + ", ".join(
        "[" + ", ".join(sp.pycode(e, fully_qualified_modules=True) for e in M) + "]"
        for M in outs))
    scope = {"math": math}
    exec("\n".join(lines), scope)
    m = dyn.m

    def evaluate(q, qd, params):
        B, n, g, C = scope["f"](*q, *qd, *params)
        return (np.array(B).reshape(m, m), np.array(n), np.array(g),
                np.array(C).reshape(m, m))

    return evaluate


def rk4(rate, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge–Kutta step of ẋ = rate(x)."""
    k1 = rate(x)
    k2 = rate(x + dt / 2 * k1)
    k3 = rate(x + dt / 2 * k2)
    k4 = rate(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def random_inertia(rng: np.random.Generator, scale: float) -> np.ndarray:
    """The rotational inertia (about its centre of mass) of a few random point masses: always
    one a rigid body has (positive semidefinite, triangle inequality), generic otherwise."""
    masses, points = rng.uniform(0.5, 1.5, 5), rng.normal(size=(5, 3))
    points -= masses @ points / masses.sum()
    inertia = sum(mk * (r @ r * np.eye(3) - np.outer(r, r)) for mk, r in zip(masses, points,
                                                                               strict=True))
    return scale * (inertia + 0.05 * np.eye(3))


def random_inertial_params(rng: np.random.Generator, spec) -> np.ndarray:
    """Physically valid random inertial parameters (and armature) around the file's values."""
    p = np.array(spec.param_values, float)
    for i in range(spec.m):
        base = K * i
        p[base] = p[base] * rng.uniform(0.5, 1.5) + rng.uniform(0.1, 1.0)
        p[base + 1: base + 4] += rng.uniform(-0.05, 0.05, 3)
        inertia = random_inertia(rng, 0.01)
        p[base + 4: base + 10] = inertia[np.triu_indices(3)]
        p[base + 10] = rng.uniform(0.0, 0.5)
    return p


def potential_energy(spec, q: np.ndarray, params: np.ndarray) -> float:
    """U(q) = Σ m_i g0 z_com,i by our own forward kinematics of the spec's numbers."""
    R, p, U = np.eye(3), np.zeros(3), 0.0
    g0 = params[K * spec.m]
    for i, joint in enumerate(spec.joints):
        E, t, a = np.array(joint.rotation), np.array(joint.translation), np.array(joint.axis)
        p = p + R @ t
        R = R @ E
        if joint.kind == "revolute":
            S = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            R = R @ (np.eye(3) + math.sin(q[i]) * S + (1 - math.cos(q[i])) * S @ S)
        else:
            p = p + R @ a * q[i]
        mass, com = params[K * i], params[K * i + 1: K * i + 4]
        U += mass * g0 * (p + R @ com)[2]
    return U
