"""The recursive derivation of a spatial chain is the Euler–Lagrange model: for random chains of 1
to 3 joints (random axes, origins, revolute and prismatic joints, full inertia tensors,
armatures), B, C and g from the Lagrangian — kinetic energy from forward kinematics, B = ∂²T/∂q̇²,
C by Christoffel symbols of that B, g = ∂U/∂q, all by plain SymPy differentiation — agree with
CRBA, Christoffel-through-intermediates and Newton–Euler at random points to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from codegen.spatial import derive_chain
from ftsm_fast.describe.chain import Body, ChainSpec, JointSpec
from tests.helpers.spatial import evaluator, random_inertia


def _rotation(rng) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


def random_chain(rng, m: int) -> ChainSpec:
    joints = []
    for i in range(m):
        axis = rng.normal(size=3)
        if i == 0:
            axis = np.array([0.0, 0.0, 1.0])  # one unit axis too: structural zeros fold
        body = Body(float(rng.uniform(0.5, 3)), tuple(rng.uniform(-0.3, 0.3, 3)),
                    tuple(map(tuple, random_inertia(rng, 0.1))))
        joints.append(JointSpec(
            name=f"j{i + 1}", kind="prismatic" if i == 1 else "revolute",
            rotation=tuple(map(tuple, _rotation(rng))),
            translation=tuple(rng.uniform(-0.5, 0.5, 3)),
            axis=tuple(axis / np.linalg.norm(axis)), body=body,
            armature=float(rng.uniform(0, 0.2))))
    return ChainSpec(name="random", source="<random>", joints=tuple(joints), g0=9.81)


def lagrangian(spec: ChainSpec, q, qd, params):
    """B, C, g of ``spec`` from T and U (symbolic in q, q̇; parameters as numbers)."""
    p = dict(zip(spec.param_names, params, strict=True))
    R, pos = sp.eye(3), sp.zeros(3, 1)
    T, U = sp.Integer(0), sp.Integer(0)
    for i, joint in enumerate(spec.joints):
        E, t = sp.Matrix(joint.rotation), sp.Matrix(joint.translation)
        a = sp.Matrix(joint.axis)
        pos = pos + R * t
        R = R * E
        if joint.kind == "revolute":
            K = sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            R = R * (sp.eye(3) + sp.sin(q[i]) * K + (1 - sp.cos(q[i])) * K * K)
        else:
            pos = pos + R * a * q[i]
        f = {k: p[f"{k}{i + 1}"] for k in ("m", "cx", "cy", "cz", "ixx", "ixy", "ixz", "iyy",
                                           "iyz", "izz", "ia")}
        com = pos + R * sp.Matrix([f["cx"], f["cy"], f["cz"]])
        Ic = sp.Matrix([[f["ixx"], f["ixy"], f["ixz"]], [f["ixy"], f["iyy"], f["iyz"]],
                        [f["ixz"], f["iyz"], f["izz"]]])
        v = com.jacobian(q) * qd
        Rdot = sum((R.diff(q[j]) * qd[j] for j in range(len(q))), sp.zeros(3, 3))
        W = R.T * Rdot  # body-frame angular velocity, skew
        w = sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
        T += f["m"] / 2 * (v.T * v)[0] + (w.T * Ic * w)[0] / 2 + f["ia"] / 2 * qd[i] ** 2
        U += f["m"] * p["g0"] * com[2]
    m = len(q)
    B = sp.Matrix(m, m, lambda i, j: sp.diff(T, qd[i], qd[j]))
    dB = [B.diff(q[k]) for k in range(m)]
    C = sp.Matrix(m, m, lambda i, j: sum(
        (dB[k][i, j] + dB[j][i, k] - dB[i][j, k]) / 2 * qd[k] for k in range(m)))
    g = sp.Matrix([sp.diff(U, q[i]) for i in range(m)])
    return B, C, g


@pytest.mark.parametrize("m", [1, 2, pytest.param(3, marks=pytest.mark.slow)])
def test_recursive_derivation_equals_the_lagrangian_model(m):
    rng = np.random.default_rng(20 + m)
    spec = random_chain(rng, m)
    q = sp.Matrix(sp.symbols(f"q1:{m + 1}", real=True))
    qd = sp.Matrix(sp.symbols(f"qd1:{m + 1}", real=True))
    params = np.array(spec.param_values)
    B, C, g = (sp.lambdify([q, qd], M.tolist(), "math") for M in lagrangian(spec, q, qd, params))
    evaluate = evaluator(derive_chain(spec))
    for _ in range(10):
        qv, qdv = rng.uniform(-np.pi, np.pi, m), rng.uniform(-2, 2, m)
        Br, nr, gr, Cr = evaluate(qv, qdv, params)
        Bl, Cl = np.array(B(qv, qdv), float), np.array(C(qv, qdv), float)
        gl = np.array(g(qv, qdv), float).ravel()
        assert np.abs(Br - Bl).max() <= 1e-12 * np.abs(Bl).max()
        assert np.abs(Cr - Cl).max() <= 1e-12 * max(np.abs(Cl).max(), 1.0)
        assert np.abs(gr - gl).max() <= 1e-12 * np.abs(gl).max()
        assert np.abs(nr - (Cl @ qdv + gl)).max() <= 1e-12 * np.abs(nr).max()
