"""Tuning a swing-up entry against the leaderboard's protocol itself: Optuna (TPE) over the
tracker's gains and the TVLQR weights that shape its surface, the objective the protocol's
overall score (all 722 cases, ~4 s a trial compiled), on a tuning seed of the random criteria
that the validation run does not use.

Every trial is appended to ``tune.jsonl`` as it ends (a crash loses nothing finished); the
best trial's gains and weights are written into the entry folder.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from ftsm_fast.realaigym import protocol as P

#: The search space: name → (low, high, log scale). Q1..Q4, R are the TVLQR weights.
SPACE = {
    "eps0": (1.0, 60.0, True), "alpha1": (0.0, 5.0, False), "width": (0.01, 2.0, True),
    "k1": (0.0, 0.5, False), "obs_eps0": (2.0, 100.0, True), "obs_eps1": (0.0, 5.0, False),
    "obs_width": (0.01, 2.0, True),
    "Q1": (0.1, 100.0, True), "Q2": (0.1, 100.0, True), "Q3": (0.01, 10.0, True),
    "Q4": (0.01, 10.0, True), "R": (0.1, 10.0, True),
}
#: The tuning runs' base seed (the validation's default is 0).
TUNING_SEED = 1000


def criterion_scores(robot: str, folder: Path, gains: dict, params: str | None,
                     criteria: tuple[str, ...], seed: int) -> dict[str, float]:
    """Each criterion's success fraction for the tracker on ``folder/trajectory.csv`` (run in
    this process; ``nominal`` is 0 or 1)."""
    from ftsm_fast.realaigym.benchmark import Settings, run_cases

    s = Settings(robot, "track_nftsm", "tracker", gains, str(folder / "trajectory.csv"),
                 params, criteria, seed)
    rows = run_cases(asdict(s), [asdict(c) for c in P.cases(s.plant(), criteria, seed)])
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(r["criterion"], []).append(r["success"])
    return {c: float(np.mean(by[c])) for c in criteria}


def overall(robot: str, folder: Path, gains: dict, params: str | None,
            seed: int = TUNING_SEED) -> tuple[float, dict]:
    """The protocol's overall score of the tracker on ``folder/trajectory.csv`` (all six
    criteria) and each criterion's."""
    scores = criterion_scores(robot, folder, gains, params, P.CRITERIA, seed)
    return float(np.mean(list(scores.values()))), scores


def tune(robot: str, folder: Path, model, plant, design, states, torques, times,
         params: str | None, trials: int, seed: int = 0) -> dict:
    """Search :data:`SPACE`; returns the best trial {gains, design, score, scores}."""
    import optuna

    from ftsm_fast.realaigym import swingup as S
    from ftsm_fast.realaigym import trajectory_file as T

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    log = folder / "tune.jsonl"
    best: dict = {"score": -math.inf}

    def objective(trial) -> float:
        nonlocal best
        x = {k: trial.suggest_float(k, lo, hi, log=lg) for k, (lo, hi, lg) in SPACE.items()}
        x["observer"] = float(trial.suggest_categorical("observer", [0, 1]))
        # the sliding-mode balancer or the LQR catch (2, TVLQR throughout, is the ablation's)
        x["feedback"] = float(trial.suggest_categorical("feedback", [0, 1]))
        d = replace(design, Q=(x["Q1"], x["Q2"], x["Q3"], x["Q4"]), R=x["R"])
        K = S.tvlqr(model, plant, states, torques, d)
        trial_folder = folder / ".trial"
        trial_folder.mkdir(exist_ok=True)
        T.write_trajectory(trial_folder / "trajectory.csv", robot, times, states, torques, K)
        gains = {k: x[k] for k in ("eps0", "alpha1", "width", "k1", "observer", "obs_eps0",
                                   "obs_eps1", "obs_width", "feedback")}
        score, scores = overall(robot, trial_folder, gains, params)
        row = {"trial": trial.number, "score": score, "scores": scores, "gains": gains,
               "design": d.to_dict()}
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"  trial {trial.number}: overall {score:.3f}"
              f" (best {max(score, best['score']):.3f})", flush=True)
        if score > best["score"]:
            best = row
        return score

    study = optuna.create_study(direction="maximize",
                                sampler=optuna.samplers.TPESampler(seed=seed))
    study.optimize(objective, n_trials=trials)
    shutil.rmtree(folder / ".trial", ignore_errors=True)
    return best


#: The variants an untuned entry is checked in on its own plant: the gains as given, without
#: the observer, with the LQR catch, with both changes.
VARIANTS = ({}, {"observer": 0.0}, {"feedback": 1.0}, {"observer": 0.0, "feedback": 1.0})


def select_variant(robot: str, folder: Path, gains: dict, params: str | None) -> tuple[dict,
                                                                                      list]:
    """The gains to ship for a plant nobody tuned for: each of :data:`VARIANTS` applied to
    ``gains`` is run on the nominal case and the model criterion of the folder's own plant
    (211 cases, about a second); the first that swings up the nominal plant with the best
    model score wins. Returns (gains, [(variant, nominal success, model score)])."""
    rows = []
    for variant in VARIANTS:
        scores = criterion_scores(robot, folder, {**gains, **variant}, params,
                                  (P.NOMINAL, "model"), 0)
        rows.append((variant, scores[P.NOMINAL] == 1.0, scores["model"]))
    best = max(range(len(rows)), key=lambda i: (rows[i][1], rows[i][2], -i))
    return {**gains, **VARIANTS[best]}, rows
