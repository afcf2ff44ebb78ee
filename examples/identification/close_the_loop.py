"""What identification buys in closed loop: law 44 tracking on a plant whose parameters are not
its description's.

The plant is MuJoCo's perturbed UR5 of ``mujoco_truth.py`` (masses, centres of mass and
inertias off the URDF's, armature 0.05–0.3 kg m², one viscous damping on every joint: the
simulator's plant friction f_d q̇ holds that), simulated by our closed loop with MuJoCo's values.
The controller's model is either the URDF's nominal values (no armature) or the estimates of
an identification from that plant's noisy logs (MuJoCo's inverse dynamics along the trajectory
of ``ftsm_fast excite``, σ 0.5 N m on τ). Same scenario (``track``), gains and seed.

    python examples/identification/close_the_loop.py --out out/identification

writes ``closed_loop.md`` and ``closed_loop.json``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import mujoco_truth as truth
import numpy as np

from ftsm_fast import load_model, run_scenario
from ftsm_fast.core.outputs import publish
from ftsm_fast.identify import fit as fits

NAME = "ur5"
DURATION = 4.0


def raw_params(model, bodies: list[dict], damping: float) -> np.ndarray:
    """Our raw parameter vector of per-joint bodies (mass, com, inertia at the com, armature)."""
    p = dict(zip(model.param_names, model.params, strict=True))
    for i, b in enumerate(bodies, start=1):
        p.update({f"m{i}": b["mass"], f"ia{i}": b["armature"]})
        p.update({f"c{a}{i}": x for a, x in zip("xyz", b["com"], strict=True)})
        p.update({f"{k}{i}": x for k, x in zip(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
                                               b["inertia"], strict=True)})
    p["f_d"] = damping
    return np.array([p[n] for n in model.param_names])


def tracking(model, params, plant) -> dict:
    ctrl = load_model(model.name)
    ctrl.params[:] = params
    run = run_scenario("track", model=ctrl, plant_params=plant, duration=DURATION)
    e = run.traj.q - run.traj.q_ref
    late = run.traj.t >= DURATION / 2
    return {"rms": np.sqrt(np.mean(e[late] ** 2, axis=0)).tolist(),
            "max": np.abs(e).max(axis=0).tolist(),
            "u_rms": np.sqrt(np.mean(run.traj.u ** 2, axis=0)).tolist()}


def closed_loop(committed: dict | None = None) -> dict:
    """Both runs; ``committed``: the excitation's row of ``synthetic.json`` (default: the
    excitation optimised again)."""
    model = load_model(NAME)
    fitted, _, _ = truth.excitation(NAME, committed)
    with tempfile.TemporaryDirectory() as tmp:
        problem, result, _, mj, _ = truth.identify_logs(Path(tmp), NAME, 3, truth.NOISE, fitted,
                                                        damping=1.0)
    estimated = fits.bodies(problem.names, result.pi, model.m)
    plant = raw_params(model, truth.mujoco_bodies(mj), 1.0)
    nominal = model.params.copy()
    nominal[model.param_names.index("f_d")] = 0.0
    return {"robot": NAME, "duration_s": DURATION,
            "nominal": tracking(model, nominal, plant),
            "identified": tracking(model, raw_params(model, estimated, 0.0), plant)}


def markdown(c: dict) -> str:
    lines = ["| controller's model | RMS tracking error, 2nd half (rad, per joint) |"
             " largest error (rad) |", "|---|---|---|"]
    for key, label in (("nominal", "the URDF's values"), ("identified", "identified")):
        r = c[key]
        lines.append(f"| {label} | {', '.join(f'{x:.2e}' for x in r['rms'])} |"
                     f" {max(r['max']):.2e} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="law 44 on the perturbed UR5")
    parser.add_argument("--out", type=Path, default=Path("out/identification"),
                        help="output folder (default out/identification; docs/identification"
                             " regenerates the committed results)")
    args = parser.parse_args(argv)
    print(publish(args.out, "closed_loop", closed_loop(), markdown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
