"""Identify the DFKI double pendulum from its logs, and compare with the lab's own model_2.0.

    python examples/identification/double_pendulum/compare.py --out out/identification

runs ``python -m ftsm_fast identify identify.toml`` into ``OUT/identified`` (the model, the report,
the figures: that command's own folder), copies its report and figures into ``OUT`` and evaluates
the lab's
identified parameter set model_2.0 (``dfki_model_2.0.yml``) with the lab's plant equations
(``plant.py`` of dfki-ric-underactuated-lab/double_pendulum, "UnderactuatedLecture" formulas, as
README.md of the shared data states them) on the same held-out samples, filtered the same way.
Writes ``comparison.md`` (the tables docs/identification.md includes) and ``comparison.json``.
The committed results in docs/identification are this script's with ``--out
docs/identification`` (regenerating them is that command, nothing a reader runs by default).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from ftsm_fast import load_model
from ftsm_fast.core.outputs import publish
from ftsm_fast.identify.pipeline import identify, load_samples, read_log, read_spec, velocity_term
from ftsm_fast.identify.report import torque_metrics

HERE = Path(__file__).resolve().parent
SPEC = HERE / "identify.toml"


def read_yml(path: Path) -> dict[str, float]:
    """The lab's flat ``key: value`` parameter file."""
    out = {}
    for line in path.read_text().splitlines():
        if ":" in line:
            key, value = line.split(":", 1)
            out[key.strip()] = float(value)
    return out


def dfki_torque(p: dict[str, float], q, qd, qdd, atan_qd) -> np.ndarray:
    """τ = M q̈ + C q̇ − G + F of the lab's plant, for (N, 2) arrays; ``atan_qd`` is
    atan(100 q̇) of F filtered as the measured torque was
    (ftsm_fast.identify.pipeline.velocity_term)."""
    I1, I2, Ir, gr, m1, m2 = p["I1"], p["I2"], p["Ir"], p["gr"], p["m1"], p["m2"]
    l1, r1, r2, g = p["l1"], p["r1"], p["r2"], p["g"]
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    M11 = I1 + I2 + m2 * l1 ** 2 + 2 * m2 * l1 * r2 * c2 + gr ** 2 * Ir + Ir
    M12 = I2 + m2 * l1 * r2 * c2 - gr * Ir
    M22 = I2 + gr ** 2 * Ir
    h = m2 * l1 * r2 * s2
    C1 = -2 * h * qd[:, 0] * qd[:, 1] - h * qd[:, 1] ** 2
    C2 = h * qd[:, 0] ** 2
    G1 = -m1 * g * r1 * np.sin(q[:, 0]) - m2 * g * (l1 * np.sin(q[:, 0])
                                                     + r2 * np.sin(q[:, 0] + q[:, 1]))
    G2 = -m2 * g * r2 * np.sin(q[:, 0] + q[:, 1])
    F = np.column_stack([p[f"b{i}"] * qd[:, i - 1] + p[f"cf{i}"] * atan_qd[:, i - 1]
                         for i in (1, 2)])
    tau1 = M11 * qdd[:, 0] + M12 * qdd[:, 1] + C1 - G1
    tau2 = M12 * qdd[:, 0] + M22 * qdd[:, 1] + C2 - G2
    return np.column_stack([tau1, tau2]) + F


def comparison(out: Path) -> dict:
    """Identify into ``out`` and evaluate both models on the held-out samples: every number
    of ``comparison.md``."""
    run = out / "identified"
    report = identify(SPEC, run)
    for path in [run / "report.json", run / "report.md", *sorted(run.glob("*.png"))]:
        shutil.copyfile(path, out / path.name)  # the published report, beside the comparison
    spec = read_spec(SPEC)
    held = load_samples(spec.validate, spec, 2)
    dfki = read_yml(HERE / "dfki_model_2.0.yml")
    # the lab's friction filtered as τ was (as our fit treats its own), and as a plant
    # evaluated on the filtered velocity would give it
    atan_qd = np.concatenate([velocity_term(read_log(p, spec.columns, 2), spec.filter,
                                            lambda v: np.arctan(100 * v)) for p in spec.validate])
    theirs = torque_metrics(held.tau, dfki_torque(dfki, held.q, held.qd, held.qdd, atan_qd))
    plain = torque_metrics(held.tau, dfki_torque(dfki, held.q, held.qd, held.qdd,
                                                 np.arctan(100 * held.qd)))
    model = load_model(run / "model")
    g, fr = dfki["g"], model.friction
    B = {q2: model.mass_matrix([0.0, q2]) for q2 in (0.0, np.pi / 2, np.pi)}
    quantities = [  # what the logs determine: inertias and gravity torques at chosen postures
        ("B22 = I2 + g_r² I_r (kg m²)", B[0.0][1, 1], dfki["I2"] + dfki["gr"] ** 2 * dfki["Ir"]),
        ("B11 at q2 = π/2 (kg m²)", B[np.pi / 2][0, 0],
         dfki["I1"] + dfki["I2"] + dfki["m2"] * dfki["l1"] ** 2
         + (dfki["gr"] ** 2 + 1) * dfki["Ir"]),
        ("(B12(q2 = 0) − B12(q2 = π))/2 = m2 l1 r2 (kg m²)", (B[0.0][0, 1] - B[np.pi][0, 1]) / 2,
         dfki["m2"] * dfki["l1"] * dfki["r2"]),
        ("gravity torque τ1 at q = (π/2, −π/2) = g (m1 r1 + m2 l1) (N m)",
         model.gravity([np.pi / 2, -np.pi / 2])[0],
         g * (dfki["m1"] * dfki["r1"] + dfki["m2"] * dfki["l1"])),
        ("gravity torque τ2 at q = (0, π/2) = g m2 r2 (N m)", model.gravity([0.0, np.pi / 2])[1],
         g * dfki["m2"] * dfki["r2"])]
    for i in (1, 2):
        quantities += [(f"viscous friction b{i} (N m s/rad)", fr["viscous"][i - 1],
                        dfki[f"b{i}"]),
                       (f"Coulomb friction of joint {i}: its largest torque (N m; ours f_c,"
                        " DFKI c_f π/2)", fr["coulomb"][i - 1], dfki[f"cf{i}"] * np.pi / 2)]
    bodies = []
    for b in report["bodies"].values():
        bodies.append({"m": b["mass"], "r": float(np.hypot(*b["com"][1:])),
                       "I": b["inertia"][0] + b["mass"] * (b["com"][1] ** 2 + b["com"][2] ** 2)})
    return {"joints": report["joints"], "ours": report["metrics"]["validate"],
            "dfki": theirs, "dfki_atan_of_filtered_velocity": plain,
            "quantities": [[w, float(a), float(b)] for w, a, b in quantities],
            "bodies": bodies, "dfki_parameters": dfki,
            "held_out": [p.name for p in spec.validate], "held_out_samples": len(held),
            "seconds": report["timings_s"]["total"]}


def markdown(c: dict) -> str:
    """``comparison.md`` of :func:`comparison`'s numbers."""
    ours, theirs, plain = c["ours"], c["dfki"], c["dfki_atan_of_filtered_velocity"]
    rows = ["| joint | ours: RMSE (N m) | DFKI model_2.0: RMSE (N m) | ours / DFKI | ours: R² |"
            " DFKI: R² | DFKI, atan of the filtered q̇: RMSE (N m) |",
            "|---|---|---|---|---|---|---|"]
    for j, name in enumerate(c["joints"]):
        rows.append(f"| {name} | {ours['rmse'][j]:.4f} | {theirs['rmse'][j]:.4f} |"
                    f" {ours['rmse'][j] / theirs['rmse'][j]:.2f} | {ours['r2'][j]:.3f} |"
                    f" {theirs['r2'][j]:.3f} | {plain['rmse'][j]:.4f} |")
    rows += ["", "| identifiable quantity | ours | DFKI model_2.0 |", "|---|---|---|"]
    rows += [f"| {what} | {a:.5g} | {b:.5g} |" for what, a, b in c["quantities"]]
    rows += ["", "| physical parameter | ours | DFKI model_2.0 |", "|---|---|---|"]
    d = c["dfki_parameters"]
    for i, b in enumerate(c["bodies"], start=1):
        rows += [f"| m{i} (kg) | {b['m']:.4f} | {d[f'm{i}']:.4f} |",
                 f"| r{i} (m) | {b['r']:.4f} | {d[f'r{i}']:.4f} |",
                 f"| I{i} about the joint axis (kg m²) | {b['I']:.5f} | {d[f'I{i}']:.5f} |"]
    ic2 = d["I2"] - d["m2"] * d["r2"] ** 2
    return "\n".join(rows) + (
        f"\n\nHeld-out runs: {', '.join(c['held_out'])} ({c['held_out_samples']} samples after"
        f" filtering). Identification (filter, stack, fit, build): {c['seconds']:.1f} s. DFKI's"
        f" model_2.0 puts link 2's inertia about its centre of mass at I2 − m2 r2² ="
        f" {ic2:.4f} kg m² (negative: no rigid body has it); every body identified here has a"
        " positive semidefinite pseudo-inertia.\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/identification"),
                        help="output folder (default out/identification; docs/identification"
                             " regenerates the committed results)")
    args = parser.parse_args(argv)
    print(publish(args.out, "comparison", comparison(args.out), markdown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
