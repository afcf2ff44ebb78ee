"""Synthetic truth by an engine no one here wrote: MuJoCo reads the UR5 and Panda URDFs itself,
its masses, centres of mass and inertias are then perturbed away from the file's (the robot is
not its nominal model) and armature and viscous damping set; its inverse dynamics (``mj_inverse``)
along the exciting trajectory of ``python -m ftsm_fast excite`` make the logs (500 Hz, 20 s). The
identification pipeline (CSV → zero-phase filter → the built-in model's generated regressor →
physical fit) then recovers MuJoCo's base parameters, and with sensor noise predicts torques on
another (random) trajectory; the noise floor is what MuJoCo's own parameters predict there.

    python examples/identification/mujoco_truth.py --out out/identification

writes ``synthetic.md`` and ``synthetic.json`` (tests/identify/test_identify_mujoco.py holds the
claims).

MuJoCo's Coulomb friction (``frictionloss``) is a constraint force solved with the dynamics, not
a function of q̇ that inverse dynamics returns, so the logs carry viscous friction only (the
friction columns are checked on the real pendulum's logs, tests/identify/test_identify.py).
"""

from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from ftsm_fast import load_model
from ftsm_fast.core.outputs import publish
from ftsm_fast.core.standard import standard_values
from ftsm_fast.describe.descriptions import ROBOTS_DIR
from ftsm_fast.identify import fit as fits
from ftsm_fast.identify.excite import excite, fourier
from ftsm_fast.identify.logs import load_samples
from ftsm_fast.identify.spec import read_spec

RATE, DURATION = 500.0, 20.0
#: Sensor noise of the noisy logs: σ on q (rad), on q̇ (rad/s) and on τ (N m).
NOISE = (1e-4, 1e-2, 0.5)
#: Finger joints fixed: MuJoCo then fuses the fingers into the hand, as our chain lumps them.
ROBOTS = {"ur5": ("ur5_robot.urdf", ()), "panda": ("panda.urdf", ("panda_finger_joint1",
                                                                  "panda_finger_joint2"))}


def mujoco_robot(name: str, rng, damping: float | None = None) -> mujoco.MjModel:
    """MuJoCo's model of the robot's URDF (meshes dropped, fingers fixed), its bodies perturbed,
    armature and damping set (random per joint, or ``damping`` on every joint)."""
    urdf, fixed = ROBOTS[name]
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", (ROBOTS_DIR / urdf).read_text(),
                  flags=re.S)
    for joint in fixed:
        text = re.sub(rf'(<joint name="{joint}" type=)"prismatic"', r'\1"fixed"', text)
    mj = mujoco.MjModel.from_xml_string(text)
    for b in range(1, mj.nbody):
        mj.body_mass[b] *= rng.uniform(0.8, 1.2)
        mj.body_ipos[b] += rng.uniform(-0.01, 0.01, 3)
        mj.body_inertia[b] *= rng.uniform(0.8, 1.2)
    # synthetic logs: no joint-limit constraint forces (the random validation trajectory may
    # leave the Panda's ranges; the exciting one keeps them)
    mj.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    mj.dof_armature[:] = rng.uniform(0.05, 0.3, mj.nv)
    mj.dof_damping[:] = rng.uniform(0.5, 2.0, mj.nv) if damping is None else damping
    return mj


def mujoco_bodies(mj) -> list[dict]:
    """Each joint's body in MuJoCo (its frame = the URDF link's): mass, com, inertia at the com
    ``[ixx, ixy, ixz, iyy, iyz, izz]``, armature."""
    out = []
    for j in range(mj.njnt):
        b = mj.jnt_bodyid[j]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, mj.body_iquat[b])
        R = R.reshape(3, 3)
        Ic = R @ np.diag(mj.body_inertia[b]) @ R.T
        out.append({"mass": float(mj.body_mass[b]), "com": mj.body_ipos[b].tolist(),
                    "inertia": [Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]],
                    "armature": float(mj.dof_armature[j])})
    return out


def mujoco_standard(mj, model) -> np.ndarray:
    """π_std of MuJoCo's bodies in our layout."""
    params = dict(zip(model.param_names, model.params, strict=True))
    for i, b in enumerate(mujoco_bodies(mj), start=1):
        params.update({f"m{i}": b["mass"], f"ia{i}": b["armature"]})
        params.update({f"c{a}{i}": x for a, x in zip("xyz", b["com"], strict=True)})
        params.update({f"{k}{i}": x for k, x in zip(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
                                                    b["inertia"], strict=True)})
    raw = np.array([params[n] for n in model.param_names])
    return standard_values("chain", model.param_names, raw,
                           {"fv": mj.dof_damping, "fc": np.zeros(mj.nv)})


def trajectory(q0: np.ndarray, rng, duration: float = 20.0):
    """A random Fourier trajectory about ``q0`` (5 harmonics of 0.05 Hz per joint) at 500 Hz."""
    coeff = rng.uniform(-0.25, 0.25, (len(q0), 2, 5))
    t = np.arange(0.0, duration, 1.0 / RATE)
    return (t, *fourier(coeff, q0, t, 2 * np.pi / duration))


def mujoco_torque(mj, q, qd, qdd) -> np.ndarray:
    data = mujoco.MjData(mj)
    out = np.empty_like(q)
    for k in range(len(q)):
        data.qpos[:], data.qvel[:], data.qacc[:] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(mj, data)
        out[k] = data.qfrc_inverse
    return out


def write_log(path, t, q, qd, tau) -> None:
    m = q.shape[1]
    header = ["time"] + [f"{p}{i}" for p in ("q", "qd", "tau") for i in range(1, m + 1)]
    np.savetxt(path, np.column_stack([t, q, qd, tau]), delimiter=",", header=",".join(header),
               comments="", fmt="%.17g")


def excitation(name: str, committed: dict | None = None):
    """The exciting trajectory of the robot: (t, q, qd, qdd) at 500 Hz over 20 s, and its
    Fourier coefficients (m, 2, H) and rest position q0 (m,): optimised by
    ``ftsm_fast.identify.excite``
    (q0 mid-range), or those of ``committed`` (a row of ``synthetic.json``: the tests replay
    the committed trajectory rather than optimise again)."""
    if committed is None:
        exc = excite(load_model(name), duration=DURATION, starts=1, rate=RATE)
        coefficients, q0 = exc.coefficients, exc.q[0]
    else:
        coefficients, q0 = committed["coefficients"], committed["q0"]
    coefficients, q0 = np.asarray(coefficients, dtype=float), np.asarray(q0, dtype=float)
    t = np.arange(0.0, DURATION, 1.0 / RATE)
    return (t, *fourier(coefficients, q0, t, 2 * np.pi / DURATION)), coefficients, q0


def identify_logs(tmp_path, name: str, seed: int, noise: tuple[float, float], fitted,
                  damping: float | None = None):
    """(problem, result, held-out samples, MuJoCo, model) of a synthetic identification with
    noise σ_q (rad) on positions and σ_τ (N m) on torques: the ``fitted`` trajectory is fitted,
    a random one held out (``damping``: :func:`mujoco_robot`'s)."""
    rng = np.random.default_rng(seed)
    model = load_model(name)
    mj = mujoco_robot(name, rng, damping)
    files = []
    for k in range(2):
        t, q, qd, qdd = fitted if k == 0 else trajectory(fitted[1][0], rng)
        tau = mujoco_torque(mj, q, qd, qdd)
        sq, sqd, st = noise
        write_log(tmp_path / f"run{k}.csv", t, q + rng.normal(0, sq, q.shape),
                  qd + rng.normal(0, sqd, qd.shape), tau + rng.normal(0, st, tau.shape))
        files.append(f"run{k}.csv")
    m = model.m
    cols = {key: [f"{key}{i}" for i in range(1, m + 1)] for key in ("q", "qd", "tau")}
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(
        f'model = "{ROBOTS_DIR / (name + ".toml")}"\ndata = ["{files[0]}"]\n'
        f'validate = ["{files[1]}"]\nfriction = ["viscous"]\n[columns]\ntime = "time"\n'
        + "".join(f"{key} = {value!r}\n".replace("'", '"') for key, value in cols.items()))
    spec = read_spec(spec_file)
    samples = load_samples(spec.data, spec, m)
    problem = fits.Problem.of(model, spec, samples)
    result = fits.estimate(problem, spec)
    return problem, result, load_samples(spec.validate, spec, m), mj, model


def recovery(name: str, fitted, coefficients, q0, tmp: Path) -> dict:
    """The noise-free base-parameter errors and the noisy prediction RMSE against the floor."""
    problem, result, _, mj, model = identify_logs(tmp / "free", name, 1, (0.0, 0.0, 0.0), fitted)
    truth = truth_base(problem, mj, model)
    typical = float(np.median(np.abs(truth)))
    err = np.abs(result.beta - truth) / np.maximum(np.abs(truth), 0.01 * typical)
    problem_n, result_n, held, mj_n, model = identify_logs(tmp / "noisy", name, 2, NOISE, fitted)
    rmse, floor = prediction_rmse(problem_n, result_n, held, mj_n, model)
    return {"robot": name, "base_parameters": len(problem.base),
            "max_relative_error": float(err.max()),
            "worst": problem.names[problem.base[int(np.argmax(err))]],
            "pseudo_inertia_min": float(fits.pseudo_inertia_eigenvalues(
                problem.names, result.pi, model.m).min()),
            "noise": list(NOISE), "rmse": rmse.tolist(), "floor": floor.tolist(),
            "coefficients": np.asarray(coefficients).tolist(), "q0": np.asarray(q0).tolist()}


def truth_base(problem, mj, model) -> np.ndarray:
    """MuJoCo's base parameters β = K π_truth in the problem's order."""
    names = model.manifest["regressor"]["standard"]
    return problem.K @ mujoco_standard(mj, model)[[names.index(n) for n in problem.names]]


def prediction_rmse(problem, result, held, mj, model) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: the RMSE of the fit's torques on the held-out samples, and of MuJoCo's own."""
    ours = problem.torque(model, held, result.pi)
    floor = mujoco_torque(mj, held.q, held.qd, held.qdd)
    return (np.sqrt(np.mean((ours - held.tau) ** 2, axis=0)),
            np.sqrt(np.mean((floor - held.tau) ** 2, axis=0)))


def markdown(rows: list[dict]) -> str:
    lines = ["| robot | base parameters | largest error, noise-free (% of the parameter) |"
             " held-out torque RMSE with noise (N m, per joint) | MuJoCo's own parameters"
             " (the floor) |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['robot']} | {r['base_parameters']} |"
                     f" {100 * r['max_relative_error']:.3f} ({r['worst']}) |"
                     f" {', '.join(f'{x:.3f}' for x in r['rmse'])} |"
                     f" {', '.join(f'{x:.3f}' for x in r['floor'])} |")
    sq, sqd, st = NOISE
    return "\n".join(lines) + (f"\n\nNoise: σ = {sq:g} rad on q, {sqd:g} rad/s on q̇, {st:g} N m"
                                " on τ (Gaussian, white, 500 Hz), filtered like the real logs.\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="MuJoCo's parameters recovered")
    parser.add_argument("--out", type=Path, default=Path("out/identification"),
                        help="output folder (default out/identification; docs/identification"
                             " regenerates the committed results)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for name in ROBOTS:
            (Path(tmp) / name / "free").mkdir(parents=True)
            (Path(tmp) / name / "noisy").mkdir(parents=True)
            rows.append(recovery(name, *excitation(name), Path(tmp) / name))
    print(publish(args.out, "synthetic", rows, markdown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
