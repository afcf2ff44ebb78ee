"""The leaderboard's scores of a benchmark's cases (DFKI's ``benchmark_scores.get_scores``) and
what a run writes: ``scores.yml`` (DFKI's format: the six fractions), ``score.json`` (overall,
per criterion with intervals, the nominal check, settings, timing), ``scores.png`` (success
over each sweep, as DFKI's benchmark plot shows it) and ``report.md`` (beside every published
entry, vendored from DFKI's ``leaderboard_results``, BSD-3).

Scoring as DFKI's code does: a criterion's score is its fraction of successful sweep points;
for the two noise criteria a point succeeds when more than half of its 10 repetitions do.
Random criteria get a 95 % Wilson interval over their points (21 or 50): the spread a rerun
with other seeds would show, treating points as independent.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ftsm_fast.realaigym import protocol as P

LEADERBOARD = Path(__file__).resolve().parent / "leaderboard"
#: The leaderboard's column names of the six criteria (its CSV), in :data:`P.CRITERIA` order.
TITLES = ("model", "velocity noise", "torque noise", "torque step response", "time delay",
          "perturbations")


def point_successes(df, criterion: str) -> np.ndarray:
    """Per sweep point of ``criterion`` (in case order) whether it counts as a success."""
    part = df[df.criterion == criterion]
    if criterion in ("measurement_noise", "u_noise"):
        return (part.groupby("index", sort=True)["success"].mean() > 0.5).to_numpy()
    return part["success"].to_numpy(dtype=bool)


def criterion_scores(df) -> dict[str, dict]:
    """Score, successes, points and (random criteria) the Wilson interval of each criterion
    present in ``df``."""
    from ftsm_fast.campaign.results import wilson

    out = {}
    for c in P.CRITERIA:
        if not (df.criterion == c).any():
            continue
        ok = point_successes(df, c)
        entry = {"score": float(ok.mean()), "successes": int(ok.sum()), "points": int(ok.size)}
        if c in P.RANDOM:
            entry["interval95"] = list(wilson(int(ok.sum()), int(ok.size)))
        out[c] = entry
    return out


def published(robot: str) -> dict[str, dict]:
    """Every published entry of ``robot``: simple name → its six fractions and overall."""
    names = {}
    with open(LEADERBOARD / f"{robot}_simulation_robustness_leaderboard_v2.csv") as f:
        for row in csv.DictReader(f):
            link = row["Controller"]
            folder = link.rsplit("/", 2)[-2] if "/" in link else link
            names[folder] = (link.split("]")[0].lstrip("["), float(row[
                "Overall Robustness Score"]))
    out = {}
    import yaml

    for path in sorted((LEADERBOARD / robot).glob("*.yml")):
        scores = yaml.safe_load(path.read_text())
        name, overall = names.get(path.stem, (path.stem, float(np.mean(list(scores.values())))))
        out[name] = {**{c: float(scores[c]) for c in P.CRITERIA}, "overall": overall,
                     "entry": path.stem}
    return out


def write_results(settings, df, out: Path, timing: dict) -> dict:
    """Write the scores of ``df`` (the per-case table) into ``out``; returns score.json's
    content."""
    import yaml

    from ftsm_fast.campaign.folder import write_text

    per = criterion_scores(df)
    score = {"robot": settings.robot, "controller": settings.controller,
             "criteria": per, "settings": asdict(settings), "timing": timing,
             "cases": int(len(df))}
    if all(c in per for c in P.CRITERIA):
        score["overall"] = float(np.mean([per[c]["score"] for c in P.CRITERIA]))
    nominal = df[df.criterion == P.NOMINAL]
    if len(nominal):
        row = nominal.iloc[0]
        score["nominal"] = {"success": bool(row.success),
                            "swingup_time": None if math.isnan(row.swingup_time)
                            else float(row.swingup_time),
                            "final_state": [float(row[k]) for k in ("q1", "q2", "qd1", "qd2")]}
    write_text(out / "score.json", json.dumps(score, indent=1) + "\n")
    write_text(out / "scores.yml", yaml.safe_dump({c: per[c]["score"] for c in per}))
    write_text(out / "report.md", report(settings.robot, score))
    plot(df, out / "scores.png", settings.robot)
    return score


def report(robot: str, score: dict) -> str:
    """``report.md``: the controller's fractions beside every published entry."""
    per = score["criteria"]
    rows = [["**this run**"] + [f"{per[c]['score']:.3f}" if c in per else "—"
                                for c in P.CRITERIA]
            + [f"{score['overall']:.3f}" if "overall" in score else "—"]]
    for name, e in sorted(published(robot).items(), key=lambda kv: -kv[1]["overall"]):
        rows.append([name] + [f"{e[c]:.3f}" for c in P.CRITERIA] + [f"{e['overall']:.3f}"])
    head = ["entry", *TITLES, "overall"]
    lines = [f"# RealAIGym robustness (v2), {robot}: `{score['controller']}`", ""]
    if "nominal" in score:
        n = score["nominal"]
        swing = "—" if n["swingup_time"] is None else f"{n['swingup_time']:.3f} s"
        final = ", ".join(f"{x:.4f}" for x in n["final_state"])
        lines += [f"Nominal plant: success {n['success']}, swing-up time {swing}, final state"
                  f" ({final}).", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    intervals = [f"{c} [{per[c]['interval95'][0]:.3f}, {per[c]['interval95'][1]:.3f}]"
                 for c in P.RANDOM if c in per]
    if intervals:
        lines += ["", "95 % Wilson intervals of the random criteria: " + ", ".join(intervals)
                  + "."]
    lines += ["", f"{score['cases']} simulations; run time {score['timing']['run_s']:.1f} s"
              f" ({score['timing']['cases_run']} run now)."]
    return "\n".join(lines) + "\n"


def plot(df, path: Path, robot: str) -> None:
    """Success over each criterion's sweep (the model criterion one row per parameter)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for ax, c, title in zip(axes.flat, P.CRITERIA, TITLES, strict=True):
        part = df[df.criterion == c]
        ax.set_title(title)
        if part.empty:
            ax.set_axis_off()
            continue
        if c == "model":
            grid = np.array([part[part.parameter == p].sort_values("index")["success"]
                             .to_numpy(float) for p in P.MODEL_PARAMETERS])
            ax.imshow(grid, aspect="auto", cmap="RdYlGn", vmin=0, vmax=1)
            ax.set_yticks(range(len(P.MODEL_PARAMETERS)), P.MODEL_PARAMETERS)
            ax.set_xlabel("sweep point (75 % … 125 %, or the range)")
        elif c == "perturbation":
            ax.bar(range(len(part)), part["success"].to_numpy(float), color="tab:green")
            ax.set_xlabel("profile")
        else:
            mean = part.groupby("value", sort=True)["success"].mean()
            ax.plot(mean.index, mean.to_numpy(), "o-")
            ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel("value")
    fig.suptitle(f"RealAIGym robustness v2, {robot}: success per sweep point")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
