"""A chain's rotor coupling (the motor of joint i carried by body i−1, κ = k_r I_m): the lab's
URDF of the DFKI double pendulum with the lab's rotor (armature g_r² I_r on both joints, I_r
lumped into link 1, κ_2 = −g_r I_r) and the lab's friction (``coulomb_law = "atan"``) is DFKI's
own plant to 1e-12 — its mass matrix and its inverse of DFKI's forward dynamics, friction
included; the coupled chain keeps B symmetric positive definite,
Ḃ − 2C skew and C q̇ + g = n (Newton–Euler against the Christoffel symbols of B); its regressor
holds κ's column (Y π = τ), which regroups into the inertia constants in a planar chain; a
robot TOML's bad rotor_coupling is refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftsm_fast.core.building import ensure_built
from ftsm_fast.core.loader import load_model as load_built
from ftsm_fast.core.standard import random_states, standard_values
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import read_parameters
from tests.helpers.dfki import dfki

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "examples/identification/double_pendulum/double_pendulum.urdf"
P = read_parameters(ROOT / "src/ftsm_fast/robots/dfki/model_1.0.yml")


def _robot(tmp_path: Path, coupling: float | None = -P.gr * P.Ir, extra: str = "",
           law: str = "atan") -> Path:
    """A robot TOML of the lab's URDF (its elbow's rotation exactly π: the published -3.1416 is
    7e-6 rad off) with DFKI's bodies: I_i about the joint axis is I_c + m r², link 1 carries
    the elbow's rotor (+I_r about the axis)."""
    text = URDF.read_text()
    (tmp_path / "pendulum.urdf").write_text(
        text.replace('rpy="-3.1416 0 0"', 'rpy="-3.141592653589793 0 0"'))
    ic = [P.I[i] - P.m[i] * P.r[i] ** 2 for i in range(2)]
    arm = P.gr ** 2 * P.Ir
    # DFKI's friction c_f atan(100 q̇) is the atan law of largest torque f_c = c_f π/2
    fc = [c * np.pi / 2 for c in P.cf]
    rows = ['name = "dfki_coupled"', 'urdf = "pendulum.urdf"', f'coulomb_law = "{law}"',
            "[joint.Joint1]", f"mass = {P.m[0]!r}", f"com = [0.0, 0.0, {-P.r[0]!r}]",
            f"inertia = [{ic[0] + P.Ir!r}, 0.0, 0.0, {ic[0]!r}, 0.0, {ic[0]!r}]",
            f"armature = {arm!r}", f"damping = {P.b[0]!r}", f"friction = {fc[0]!r}",
            "[joint.Joint2]", f"mass = {P.m[1]!r}", f"com = [0.0, 0.0, {P.r[1]!r}]",
            f"inertia = [{ic[1]!r}, 0.0, 0.0, {ic[1]!r}, 0.0, {ic[1]!r}]",
            f"armature = {arm!r}", f"damping = {P.b[1]!r}", f"friction = {fc[1]!r}"]
    if coupling is not None:
        rows.append(f"rotor_coupling = {coupling!r}")
    path = tmp_path / "robot.toml"
    path.write_text("\n".join(rows) + "\n" + extra)
    return path


def _check_identities(model, states: dict, *, symmetric: float, skew: float, rel: float,
                      abs_: float) -> None:
    """At every state: B symmetric positive definite, Ḃ − 2C skew (Ḃ by central differences
    along q̇) and C q̇ + g = Newton–Euler's n."""
    for q, qd in zip(states["q"], states["qd"], strict=True):
        B = model.mass_matrix(q)
        assert np.allclose(B, B.T, atol=symmetric) and np.linalg.eigvalsh(B).min() > 0
        h = 1e-6
        Bdot = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        S = Bdot - 2 * model.coriolis(q, qd)
        assert np.allclose(S, -S.T, atol=skew)
        assert model.coriolis(q, qd) @ qd + model.gravity(q) == pytest.approx(
            model.bias(q, qd), rel=rel, abs=abs_)


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("coupled")
    return ensure_built(_robot(folder), folder / "built", replace=True)


def test_the_coupled_chain_is_dfkis_plant(coupled):
    dfki()
    from ftsm_fast.testing.dfki import dfki_plant

    plant = dfki_plant(P, gear_ratio=P.gr)  # its friction included
    assert coupled.param_names[-4:] == ("rc2", "g0", "f_s", "f_d")
    rng = np.random.default_rng(11)
    for _ in range(25):
        x, u = rng.uniform(-3, 3, 4), rng.uniform(-4, 4, 2)
        M = np.asarray(plant.mass_matrix(x))
        assert coupled.mass_matrix(x[:2]) == pytest.approx(M, rel=1e-12, abs=1e-14)
        qdd = np.asarray(plant.forward_dynamics(x, u))
        tau = coupled.inverse_dynamics(x[:2], x[2:], qdd)
        assert tau == pytest.approx(u, rel=1e-11, abs=1e-11)
        # (the forward dynamics has the rigid bodies only: the joints' friction is the plant's)
        friction = np.asarray(P.b) * x[2:] + np.asarray(P.cf) * np.arctan(100 * x[2:])
        free = coupled.forward_dynamics(x[:2], x[2:], u - friction)
        assert free == pytest.approx(qdd, rel=1e-10, abs=1e-10)


def test_without_the_coupling_the_chain_misses_dfkis_m12(tmp_path):
    """The same robot without rotor_coupling: B12 is off by exactly g_r I_r (what the coupling
    adds), everything else equal."""
    plain = ensure_built(_robot(tmp_path, None), tmp_path / "built", replace=True)
    assert "rc2" not in plain.param_names and "rc1" not in plain.param_names
    q = np.array([0.4, -1.1])
    B = plain.mass_matrix(q)
    theirs = np.array([[P.I[0] + P.I[1] + P.m[1] * P.l[0] ** 2 + 2 * P.m[1] * P.l[0] * P.r[1]
                        * np.cos(q[1]) + (P.gr ** 2 + 1) * P.Ir,
                        P.I[1] + P.m[1] * P.l[0] * P.r[1] * np.cos(q[1]) - P.gr * P.Ir],
                       [0.0, P.I[1] + P.gr ** 2 * P.Ir]])
    assert B[0, 1] - theirs[0, 1] == pytest.approx(P.gr * P.Ir, rel=1e-9)
    assert B[0, 0] == pytest.approx(theirs[0, 0], rel=1e-12)
    assert B[1, 1] == pytest.approx(theirs[1, 1], rel=1e-12)


def test_the_coupled_chain_keeps_the_lagrangian_identities(coupled):
    """B symmetric positive definite, Ḃ − 2C skew (Ḃ by central differences along q̇) and
    C q̇ + g = n, with κ_2 ten times the lab's (to make the term count)."""
    params = dict(zip(coupled.param_names, coupled.params, strict=True))
    coupled.params[coupled.param_names.index("rc2")] = 10 * params["rc2"]
    try:
        _check_identities(coupled, random_states(2, 30, seed=8), symmetric=1e-14, skew=1e-7,
                          rel=1e-10, abs_=1e-12)
    finally:
        coupled.params[coupled.param_names.index("rc2")] = params["rc2"]


def test_the_regressor_holds_the_couplings_column(coupled):
    names = coupled.manifest["regressor"]["standard"]
    assert names[-1] == "rc2"
    fr = coupled.friction
    pi = standard_values("chain", coupled.param_names, coupled.params,
                         {"fv": fr["viscous"], "fc": fr["coulomb"]})
    s = random_states(2, 20, seed=9)
    Y = coupled.regressor(s["q"], s["qd"], s["qdd"])
    tau = coupled.inverse_dynamics(s["q"], s["qd"], s["qdd"])
    assert np.allclose(Y @ pi, tau, rtol=1e-10, atol=1e-12)
    assert np.abs(Y[:, :, -1]).max() > 0.1  # κ's column is no zero column
    # in a planar chain κ_2 regroups (the lab's three inertia constants M11, M12, M22 take it)
    base = coupled.manifest["regressor"]["base_expressions"]
    assert "ixx2 + rc2" in base and "ia2 - rc2" in base


@pytest.mark.parametrize("value, message", [
    ('"big"', "field 'rotor_coupling'"),
    ("inf", "field 'rotor_coupling'"),
])
def test_a_bad_rotor_coupling_is_refused_by_name(tmp_path, value, message):
    from ftsm_fast.describe.descriptions import load_spec

    path = _robot(tmp_path, None)
    path.write_text(path.read_text() + f"rotor_coupling = {value}\n")
    with pytest.raises(SpecError, match=message):
        load_spec(path)


@pytest.fixture(scope="module")
def ur5_coupled(tmp_path_factory):
    """The UR5 with a rotor coupling on its joints 2–6 (axes in every direction of their
    parents' frames)."""
    from ftsm_fast.describe.descriptions import load_spec

    folder = tmp_path_factory.mktemp("ur5c")
    names = load_spec("ur5").joint_names
    rows = ['name = "ur5_coupled"', f'urdf = "{ROOT / "src/ftsm_fast/robots/ur5_robot.urdf"}"']
    for k, name in enumerate(names[1:], start=1):
        rows += [f"[joint.{name}]", f"armature = {0.02 * k!r}", f"rotor_coupling = {0.01 * k!r}"]
    path = folder / "ur5_coupled.toml"
    path.write_text("\n".join(rows) + "\n")
    return ensure_built(path, folder / "built", replace=True)


def test_a_spatial_chains_couplings_keep_the_identities_and_the_regressor(ur5_coupled):
    """In 3-D the coupled joints' parents turn about other axes: the same identities, and
    Y π = τ with every κ. No κ is a base parameter of its own: κ q̇_j (a·ω_{j−1}) is the cross
    term of a child inertia κ a aᵀ about the joint axis, less κ a aᵀ in the parent and κ of
    armature, so every κ regroups into those (its value matters to the physical fit's
    constraints, not to the torques' span)."""
    model = ur5_coupled
    s = random_states(model.m, 8, seed=12)
    _check_identities(model, s, symmetric=1e-13, skew=1e-6, rel=1e-9, abs_=1e-10)
    fr = model.friction
    pi = standard_values("chain", model.param_names, model.params,
                         {"fv": fr["viscous"], "fc": fr["coulomb"]})
    Y = model.regressor(s["q"], s["qd"], s["qdd"])
    assert np.allclose(Y @ pi, model.inverse_dynamics(s["q"], s["qd"], s["qdd"]), rtol=1e-9,
                       atol=1e-10)
    reg = model.manifest["regressor"]
    assert not any(name.startswith("rc") for name in reg["base"])
    for k in range(3, model.m + 1):
        assert any(f"rc{k}" in e for e in reg["base_expressions"]), k
    # the shoulder-lift's rotor turns about an axis square to the shoulder-pan's: a·ω_1 = 0,
    # so κ_2 acts on nothing (a zero column, in no base parameter)
    assert not any("rc2" in e for e in reg["base_expressions"])
    assert np.abs(Y[:, :, reg["standard"].index("rc2")]).max() < 1e-12
    plain = len(load_built("ur5").manifest["regressor"]["base"])
    assert len(reg["base"]) == plain  # the couplings add no identifiable combination
