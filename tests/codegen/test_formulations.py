"""Forward dynamics by the articulated-body algorithm and by the LDLᵀ of the CRBA's B agree with
each other and with Pinocchio's ``aba`` (which reads the URDF with its own parser), on real
robot files at random states and physically valid random parameters; the build keeps the
route with fewer counted operations and says so in the manifest.

Both routes are evaluated through the generator's own optimisation and the CasADi backend (the
same programs every backend prints), not through a built model, so the route the build did not
keep is checked too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from codegen.build import compiled
from codegen.derive import derive_any
from codegen.emit.casadi_backend import to_function
from codegen.emit.cse import optimize
from codegen.formulations import choose, total_ops
from codegen.kernels import KernelBuilder
from ftsm_fast.describe.descriptions import load_spec
from tests.helpers.spatial import (
    PANDA,
    UR5,
    pinocchio_model,
    pinocchio_q,
    random_inertial_params,
    set_pinocchio_params,
)

#: KUKA's iiwa 14 (rbd-benchmarks): its joint frames' rpy give π/2 to 11 digits, so its rotation
#: entries are 4.9e-12 off 0 and 1 before the reader folds them.
IIWA = Path(__file__).resolve().parents[2] / "benchmarks/robot_files/iiwa.urdf"
#: DFKI's double pendulum (its elbow's rpy −3.1416: no right angle).
PENDULUM = Path(__file__).resolve().parents[2] / \
    "examples/identification/double_pendulum/double_pendulum.urdf"
#: The agreement of two float64 routes through ~2000 operations (relative to the largest entry).
TOL = 1e-12


def _routes(spec) -> dict[tuple[str, str], object]:
    """(kernel, formulation) → CasADi function, for f and forward_dynamics."""
    kernels = KernelBuilder(derive_any(spec)).dynamics_kernels()
    return {(k.name, k.formulation): to_function(optimize(k), spec.name) for k in kernels
            if k.name in ("f", "forward_dynamics")}


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


@pytest.mark.parametrize("path, tip", [(UR5, None), (PANDA, "panda_hand"), (IIWA, None)],
                         ids=["ur5", "panda", "iiwa"])
def test_articulated_body_algorithm_and_ldl_agree_with_pinocchio_aba(path, tip):
    spec = load_spec(path, tip=tip)
    routes = _routes(spec)
    assert {f for _, f in routes} == {"ldl", "aba"}
    pm = pinocchio_model(path, spec)
    rng = np.random.default_rng(11)
    for trial in range(12):
        params = np.array(spec.param_values) if trial < 4 else random_inertial_params(rng, spec)
        set_pinocchio_params(pm, spec, params)
        q, qd, u = rng.uniform(-np.pi, np.pi, spec.m), rng.uniform(-3, 3, spec.m), \
            rng.uniform(-30, 30, spec.m)
        expected = pin.aba(pm, pm.createData(), pinocchio_q(pm, q), qd, u)
        free = pin.aba(pm, pm.createData(), pinocchio_q(pm, q), qd, np.zeros(spec.m))
        for formulation in ("ldl", "aba"):
            acc = np.array(routes[("forward_dynamics", formulation)](q, qd, u, params)).ravel()
            f = np.array(routes[("f", formulation)](q, qd, params)).ravel()
            assert rel(acc, expected) < 1e-10, (formulation, trial)
            assert rel(f, free) < 1e-10, (formulation, trial)
        pair = [np.array(routes[("forward_dynamics", f)](q, qd, u, params)).ravel()
                for f in ("ldl", "aba")]
        assert rel(pair[1], pair[0]) < TOL, trial


def test_frames_within_1e10_of_a_right_angle_are_folded_to_exact_zeros_and_ones():
    """So the generated code folds them away (a multiplication by 4.9e-12 is an operation);
    the routes above still agree with Pinocchio reading the same file unfolded."""
    rotations = np.array([j.rotation for j in load_spec(IIWA).joints])
    assert set(np.unique(rotations)) <= {-1.0, 0.0, 1.0}
    assert np.count_nonzero(rotations) == 3 * len(rotations)
    # but only where the frame stays a rotation: DFKI's pendulum has rpy −3.1416, a cosine
    # 2.7e-11 off −1 beside a sine of 7.3e-6, and folding the cosine alone would break it
    (_, elbow) = load_spec(PENDULUM).joints
    R = np.array(elbow.rotation)
    assert R[1, 1] != -1.0 and abs(R[1, 1] + 1.0) < 1e-10
    assert np.abs(R @ R.T - np.eye(3)).max() < 1e-15


def test_a_chain_with_rotor_coupling_has_no_articulated_route(tmp_path):
    """ABA as written has no term for a rotor riding on the previous body: such a chain keeps
    the LDLᵀ route alone."""
    from tests.codegen.test_rotor_coupling import _robot

    spec = load_spec(_robot(tmp_path))
    assert spec.coupled
    assert {f for _, f in _routes(spec)} == {"ldl"}


def test_choose_keeps_the_cheapest_route_per_kernel_and_reports_every_count():
    spec = load_spec("ur5")
    kernels = [k for k in KernelBuilder(derive_any(spec)).dynamics_kernels()
               if k.name in ("forward_dynamics", "gravity")]
    programs = [compiled(optimize(k), spec.name) for k in kernels]
    kept, counted = choose(programs)
    assert [p.kernel.name for p in kept] == ["gravity", "forward_dynamics"]
    ops = {p.kernel.formulation: total_ops(p) for p in programs
           if p.kernel.name == "forward_dynamics"}
    assert counted == {"forward_dynamics": ops}
    assert kept[1].kernel.formulation == min(ops, key=ops.get)
    # a route listed later with the same count does not displace the first
    same = [programs[0], programs[1], programs[1]]
    assert choose(same)[0][1] is programs[1]
