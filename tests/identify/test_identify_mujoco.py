"""MuJoCo's parameters recovered (examples/identification/mujoco_truth.py): noise-free logs of
the UR5 and the Panda give MuJoCo's base parameters within 1 %, physically consistent; noisy logs
predict held-out torques at the noise floor (what MuJoCo's own parameters predict); the committed
results hold within 1 %. MuJoCo's Coulomb friction (``frictionloss``) is a
constraint force solved with the dynamics, not a function of q̇ that inverse dynamics returns, so
the logs carry viscous friction only (the Coulomb columns are proved on the real pendulum's logs,
tests/identify/test_identify.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples/identification"
sys.path.insert(0, str(EXAMPLES))
import mujoco_truth as truth  # noqa: E402

COMMITTED = EXAMPLES.parent.parent / "docs/identification/synthetic.json"


def excitation(name: str):
    """The robot's exciting trajectory: the committed coefficients ``ftsm_fast excite`` found."""
    rows = {r["robot"]: r for r in json.loads(COMMITTED.read_text())}
    return truth.excitation(name, rows[name])[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_noise_free_logs_recover_mujocos_base_parameters_within_1_percent(name, tmp_path):
    problem, result, _, mj, model = truth.identify_logs(tmp_path, name, 1, (0.0, 0.0, 0.0),
                                                        excitation(name))
    beta = truth.truth_base(problem, mj, model)
    assert truth.fits.pseudo_inertia_eigenvalues(problem.names, result.pi, model.m).min() \
        >= -1e-9
    # a base parameter is recovered when within 1 % of itself; those much smaller than the
    # typical one (a residual first moment of 1e-6 kg m) within 1 % of that typical size
    typical = np.median(np.abs(beta))
    err = np.abs(result.beta - beta)
    bad = [(problem.names[c], b, t) for c, b, t, e in zip(problem.base, result.beta, beta, err,
                                                         strict=True)
           if e > 0.01 * max(abs(t), 0.01 * typical)]
    assert not bad


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_noisy_logs_predict_held_out_torques_at_the_noise_floor(name, tmp_path):
    problem, result, held, mj, model = truth.identify_logs(tmp_path, name, 2, truth.NOISE,
                                                           excitation(name))
    rmse, floor = truth.prediction_rmse(problem, result, held, mj, model)
    assert np.all(rmse <= 1.05 * floor + 1e-3), (rmse, floor)


def test_committed_synthetic_results_recover_within_1_percent():
    rows = json.loads(COMMITTED.read_text())
    assert {r["robot"] for r in rows} == {"ur5", "panda"}
    assert all(r["max_relative_error"] < 0.01 for r in rows)


@pytest.mark.slow
def test_identified_controller_model_tracks_where_the_urdfs_values_lose_a_joint():
    """examples/identification/close_the_loop.py: law 44 on the perturbed UR5."""
    import close_the_loop

    rows = {r["robot"]: r for r in json.loads(COMMITTED.read_text())}
    c = close_the_loop.closed_loop(rows["ur5"])
    assert max(c["identified"]["rms"]) < 1e-4
    assert max(c["identified"]["max"]) < 0.1 * max(c["nominal"]["max"])
