"""Identify the DFKI double pendulum from its logs by cross-validation, beside the lab's own
identification refit on the same logs and the lab's published model_2.0.

    python examples/identification/double_pendulum/compare.py --out out/identification

runs ``python -m ftsm_fast identify identify.toml --cv --compare dfki`` into ``OUT/identified``
(the model, the report, ``cv.md``, the lab's ``model_parameters.yml`` of ours: that command's own
folder), copies its report, CV table and figures into ``OUT`` and writes ``comparison.md`` (the
tables docs/identification.md includes: the held-out figures are those of the
leave-one-log-out cross-validation, every model scored on the same held-out samples) and
``comparison.json``, and ``free_simulation.png`` (one held-out log: measured, ours, DFKI's). The
committed results in docs/identification are this script's with ``--out docs/identification``.
Needs DFKI's ``double_pendulum`` package (the refit is the lab's code).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from ftsm_fast import load_model
from ftsm_fast.core.outputs import publish
from ftsm_fast.describe.double_pendulum import read_parameters
from ftsm_fast.identify.pipeline import identify

HERE = Path(__file__).resolve().parent
SPEC = HERE / "identify.toml"


def comparison(out: Path, cv: bool = True) -> dict:
    """Identify into ``out`` by cross-validation with the DFKI comparison: every number of
    ``comparison.md``. ``cv=False`` cross-validates the spec's own choices alone (they are what
    the full cross-validation picked: the same numbers, in a third of the time)."""
    run = out / "identified"
    report = identify(SPEC, run, cv=cv, compare="dfki")
    for path in [run / "report.json", run / "report.md", run / "cv.md", run / "cv.json",
                 *sorted(run.glob("*.png"))]:
        shutil.copyfile(path, out / path.name)  # the published report, beside the comparison
    cv = report["cv"]
    dfki = read_parameters(HERE / "dfki_model_2.0.yml")
    model = load_model(run / "model")
    g, fr = dfki.g, model.friction
    B = {q2: model.mass_matrix([0.0, q2]) for q2 in (0.0, np.pi / 2, np.pi)}
    (I1, I2), (m1, m2), (l1, _), (r1, r2), Ir, gr = dfki.I, dfki.m, dfki.l, dfki.r, dfki.Ir, \
        dfki.gr
    quantities = [  # what the logs determine: inertias and gravity torques at chosen postures
        ("B22 = I2 + g_r² I_r (kg m²)", B[0.0][1, 1], I2 + gr ** 2 * Ir),
        ("B11 at q2 = π/2 (kg m²)", B[np.pi / 2][0, 0], I1 + I2 + m2 * l1 ** 2
         + (gr ** 2 + 1) * Ir),
        ("(B12(q2 = 0) − B12(q2 = π))/2 = m2 l1 r2 (kg m²)", (B[0.0][0, 1] - B[np.pi][0, 1]) / 2,
         m2 * l1 * r2),
        ("gravity torque τ1 at q = (π/2, −π/2) = g (m1 r1 + m2 l1) (N m)",
         model.gravity([np.pi / 2, -np.pi / 2])[0], g * (m1 * r1 + m2 * l1)),
        ("gravity torque τ2 at q = (0, π/2) = g m2 r2 (N m)", model.gravity([0.0, np.pi / 2])[1],
         g * m2 * r2)]
    for i in (1, 2):
        quantities += [(f"viscous friction b{i} (N m s/rad)", fr["viscous"][i - 1],
                        dfki.b[i - 1]),
                       (f"Coulomb friction of joint {i}: its largest torque (N m; ours f_c,"
                        " DFKI c_f π/2)", fr["coulomb"][i - 1], dfki.cf[i - 1] * np.pi / 2)]
    return {"joints": report["joints"], "choice": cv["choice"], "ours": cv["held_out_rmse"],
            "dfki_refit": cv["peers"]["dfki_refit"], "dfki": cv["peers"]["dfki_file"],
            "free_simulation": cv["free_simulation"],
            "quantities": [[w, float(a), float(b)] for w, a, b in quantities],
            "dfki_parameters": {k: v for k, v in report["dfki_parameters"].items()
                                if k != "source"},
            "seconds": report["timings_s"]["total"],
            "cv_seconds": report["timings_s"]["cross-validation"]}


def markdown(c: dict) -> str:
    """``comparison.md`` of :func:`comparison`'s numbers."""
    ours, refit, theirs = c["ours"], c["dfki_refit"], c["dfki"]
    rows = ["| joint | ours | DFKI's method refit | DFKI model_2.0 | ours / refit |"
            " ours / model_2.0 |", "|---|---|---|---|---|---|"]
    for j, name in enumerate(c["joints"]):
        rows.append(f"| {name} | {ours['mean'][j]:.4f} | {refit['mean'][j]:.4f} |"
                    f" {theirs['mean'][j]:.4f} | {ours['mean'][j] / refit['mean'][j]:.2f} |"
                    f" {ours['mean'][j] / theirs['mean'][j]:.2f} |")
    rows += ["", "Spread over the folds (min – max, N m):", "",
             "| joint | ours | DFKI's method refit | DFKI model_2.0 |", "|---|---|---|---|"]
    for j, name in enumerate(c["joints"]):
        rows.append(f"| {name} | " + " | ".join(f"{r['min'][j]:.4f} – {r['max'][j]:.4f}"
                                                 for r in (ours, refit, theirs)) + " |")
    names = {"ours": "ours", "dfki_refit": "DFKI's method refit", "dfki_file": "DFKI model_2.0"}
    rows += ["", "| free simulation | model | " + " | ".join(
        f"{j} angle RMSE (rad)" for j in c["joints"]) + " |", "|---|---|---|---|"]
    for length, models in c["free_simulation"].items():
        for name, r in models.items():
            rows.append(f"| {length} s windows | {names[name]} | "
                        + " | ".join(f"{x:.4f}" for x in r["rmse"]) + " |")
    rows += ["", "| identifiable quantity | ours | DFKI model_2.0 |", "|---|---|---|"]
    rows += [f"| {what} | {a:.5g} | {b:.5g} |" for what, a, b in c["quantities"]]
    p = c["dfki_parameters"]
    choice = ", ".join(f"{k} = {v}" for k, v in c["choice"].items())
    return "\n".join(rows) + (
        f"\n\nHeld-out torque RMSE (N m): the mean over the six leave-one-log-out folds, every"
        f" model on the same held-out samples (the spec's filter, friction of the filtered q̇)."
        f" The cross-validation's choice: {choice}. Our model as the lab's file"
        f" (model_parameters.yml): the rigid-body torques differ from the model's by at most"
        f" {p['max_rigid_body_torque_difference']:.3g} N m (the identified centres of mass lie"
        f" off the links' lines, which the lab's plant cannot hold). Identification with the"
        f" cross-validation and the lab's refits: {c['seconds']:.0f} s (the cross-validation"
        f" {c['cv_seconds']:.0f} s).\n")


def figure(cv_json: Path, out: Path) -> Path:
    """``free_simulation.png``: the first held-out log's first 2 s free simulation, measured
    against ours and DFKI's (the refit and model_2.0)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = json.loads(cv_json.read_text())["free_simulation_trace"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.4), sharex=True)
    t = np.asarray(tr["ours"]["t"])
    labels = {"ours": "ours", "dfki_refit": "DFKI's method refit", "dfki_file": "DFKI model_2.0"}
    for j, ax in enumerate(axes):
        ax.plot(t - t[0], np.asarray(tr["ours"]["measured"])[:, j], "k", lw=1.5,
                label="measured")
        for name, label in labels.items():
            ax.plot(t - t[0], np.asarray(tr[name]["simulated"])[:, j], lw=1.0, ls="--",
                    label=label)
        ax.set_ylabel(f"q{j + 1} (rad)")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"free simulation on held-out {tr['log']} (its fold's models)", fontsize=9)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    path = out / "free_simulation.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/identification"),
                        help="output folder (default out/identification; docs/identification"
                             " regenerates the committed results)")
    args = parser.parse_args(argv)
    print(publish(args.out, "comparison", comparison(args.out), markdown))
    figure(args.out / "cv.json", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
