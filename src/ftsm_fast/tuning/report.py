"""A tune's results: the best trial (or the Pareto front), validated as campaigns on fresh draws
beside the registry's gains; ``best.toml``, ``summary.json``, ``summary.md``, the figures."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from ftsm_fast.campaign.execute import run_campaign
from ftsm_fast.campaign.folder import write_text
from ftsm_fast.core.gains import gains_toml
from ftsm_fast.core.outputs import json_text
from ftsm_fast.tuning.objective import COLUMNS, OBJECTIVES, metrics
from ftsm_fast.tuning.spec import Tuning

#: The most Pareto points validated (spread along the front's first objective).
MAX_VALIDATED = 8
DETERMINISM = ("the same spec and seed give the same trials and the same best gains with the"
               " same block size (trials asked in blocks of the worker slots of the study's"
               " first run: 1 with --workers 1); with another block size only which trials are"
               " sampled differs")


def _key(t: Tuning, values) -> tuple:
    """A sort key: better first in each objective, in the order the spec lists them."""
    return tuple(-v if d == "maximize" else v for d, v in zip(t.directions, values, strict=True))


def complete_trials(study) -> list:
    from optuna.trial import TrialState

    return [tr for tr in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))]


#: One objective: trials tied at the best value are ranked by these metrics (then by number).
TIE_BREAK = ("rms_p95", "tv_u_median", "max_abs_u_p95")


def best_and_pareto(t: Tuning, study) -> tuple:
    """(best trial, Pareto trials). One objective: no front; the best value, ties (a success
    rate saturates) broken by :data:`TIE_BREAK`, then the lowest trial number. Several: the
    front sorted by the first objective, then the next; its first is the best."""
    if len(t.objectives) == 1:
        best = study.best_trial.values
        tied = [tr for tr in complete_trials(study) if tr.values == best]

        def rank(tr):
            m = tr.user_attrs["metrics"]
            return (*(math.inf if m[k] is None else m[k] for k in TIE_BREAK), tr.number)
        return min(tied, key=rank), []
    front = sorted(study.best_trials, key=lambda tr: (_key(t, tr.values), tr.number))
    return front[0], front


def _spread(front: list, count: int) -> list:
    if len(front) <= count:
        return front
    picks = sorted({round(i * (len(front) - 1) / (count - 1)) for i in range(count)})
    return [front[i] for i in picks]


def validate(t: Tuning, out: Path, client, label: str, gains: dict) -> dict:
    """Gains ``gains`` as a campaign on fresh draws (validation_seed, validation_runs) into
    ``out/validation/label``; its pooled metrics, and per level its success with the 95 %
    Wilson interval."""
    import pyarrow.parquet as pq

    c = dataclasses.replace(t.campaign, runs=t.validation_runs, seed=t.validation_seed,
                            gains={t.controller: dict(gains)})
    folder = out / "validation" / label
    summary = run_campaign(c, folder, client=client, progress=False)
    table = pq.read_table(folder / "runs.parquet", columns=list(COLUMNS))
    m = metrics({k: table[k].to_numpy() for k in COLUMNS})
    return {"folder": f"validation/{label}", "metrics": _finite(m),
            "levels": [{"level": g["level"], "successes": g["successes"], "runs": g["runs"],
                        "wilson95": g["wilson95"]} for g in summary["groups"]]}


def _finite(m: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in m.items()}


def _searched(t: Tuning, gains: dict) -> dict:
    return {d.gain: gains[d.gain] for d in t.space}


def _trial_row(t: Tuning, tr) -> dict:
    return {"trial": tr.number, "values": [None if not math.isfinite(v) else v
                                           for v in tr.values],
            "gains": _searched(t, tr.user_attrs["gains"]), "metrics": tr.user_attrs["metrics"],
            "registry_defaults": bool(tr.user_attrs.get("registry_defaults", False))}


def importances(t: Tuning, study) -> dict:
    """fANOVA importance of each searched parameter per objective (Optuna's evaluator, seeded;
    a value that is not finite counts as the worst finite one); None with fewer than 4 trials
    or a single parameter."""
    import optuna

    trials = complete_trials(study)
    if len(trials) < 4 or len(t.space) < 2:
        return {o: None for o in t.objectives}
    out = {}
    for i, o in enumerate(t.objectives):
        finite = [tr.values[i] for tr in trials if math.isfinite(tr.values[i])]
        if len(set(finite)) < 2:
            out[o] = None
            continue
        worst = min(finite) if t.directions[i] == "maximize" else max(finite)
        evaluator = optuna.importance.FanovaImportanceEvaluator(seed=0)
        try:
            imp = optuna.importance.get_param_importances(
                study, evaluator=evaluator,
                target=lambda tr, i=i, w=worst: tr.values[i] if math.isfinite(tr.values[i])
                else w)
        except (RuntimeError, ValueError):  # e.g. no variance the forest can split on
            out[o] = None
            continue
        out[o] = {k: float(v) for k, v in sorted(imp.items())}
    return out


def finish(t: Tuning, out: Path, study, client) -> dict:
    """Validate, then write best.toml, summary.json, summary.md and the figures."""
    from ftsm_fast.sim.plots import tune_figures

    best, front = best_and_pareto(t, study)
    default_trial = next((tr for tr in complete_trials(study)
                          if tr.user_attrs.get("registry_defaults")), None)
    best_gains = best.user_attrs["gains"]
    # a trial's folder is named by its number: a resumed study's new best gets its own
    validated = {"best": validate(t, out, client, f"trial-{best.number}", best_gains),
                 "default": validate(t, out, client, "default", t.fixed)}
    registry = t.registry_gains()
    # the spec's fixed gains (trial 0, "default") are the registry's unless [gains] set some:
    # then the registry's own gains are validated too, as a row of their own
    own = None if all(t.fixed[k] == v for k, v in registry.items()) else {
        "gains": _searched(t, registry), "all_gains": registry,
        "validation": validate(t, out, client, "registry", registry)}
    compared = {label: {"gains": {k: v for k, v in gains.items() if v != t.fixed[k]},
                        "all_gains": gains,
                        "validation": validate(t, out, client, f"compare-{label}", gains)}
                for label, gains in t.compare.items()}
    pareto = []
    picked = {tr.number for tr in _spread(front, MAX_VALIDATED)}
    for tr in front:
        row = _trial_row(t, tr)
        row["validation"] = (validated["best"] if tr.number == best.number else
                             validate(t, out, client, f"trial-{tr.number}",
                                      tr.user_attrs["gains"]) if tr.number in picked else None)
        pareto.append(row)
    summary = {
        "tune": t.to_dict(), "study": study.study_name, "storage": "study.db",
        "sampler": "TPE" if len(t.objectives) == 1 else "NSGA-II",
        "block": study.user_attrs["block"], "determinism": DETERMINISM,
        "objectives": [{"name": o, "direction": OBJECTIVES[o][0], "meaning": OBJECTIVES[o][1]}
                       for o in t.objectives],
        "best": {**_trial_row(t, best), "all_gains": best_gains,
                 "validation": validated["best"]},
        "default": {"trial": None if default_trial is None else default_trial.number,
                    "gains": _searched(t, t.fixed), "all_gains": t.fixed,
                    "metrics": None if default_trial is None else
                    default_trial.user_attrs["metrics"], "validation": validated["default"]},
        "compared": compared,
        **({"registry": own} if own is not None else {}),
        "trials": [_trial_row(t, tr) for tr in complete_trials(study)],
        "pareto": pareto, "importances": importances(t, study)}
    comment = (f"Tuned gains of {t.controller} on {t.campaign.scenario} of"
               f" {Path(t.campaign.model).name}: trial {best.number} of study"
               f" {study.study_name}\n(python -m ftsm_fast tune). Use: python -m ftsm_fast"
               f" simulate {t.campaign.scenario} --gains best.toml;\na campaign spec's"
               ' gains = "best.toml"; python -m ftsm_fast gains best.toml --header FILE.h (C);'
               " the FMU's start values.")
    c = t.campaign
    tuned = {"model": c.model, "scenario": c.scenario, "plant": c.plant, "rate": c.rate,
             "duration": c.duration, "substeps": c.substeps}
    write_text(out / "best.toml", gains_toml({t.controller: best_gains}, comment, tuned))
    write_text(out / "summary.json", json_text(summary, allow_nan=False))
    write_text(out / "summary.md", summary_markdown(summary) + "\n")
    summary["figures"] = tune_figures(summary, out)
    return summary


def _g(x) -> str:
    return "—" if x is None else f"{x:.4g}"


def summary_markdown(summary: dict) -> str:
    """The tune as Markdown: the searched gains (registry vs tuned) and both gain sets on the
    validation draws."""
    t = summary["tune"]
    c = t["campaign"]
    names = list(summary["best"]["gains"])
    lines = [f"{c['controllers'][0]} on {c['scenario']} of {Path(c['model']).name}:"
             f" {len(summary['trials'])} trials of {c['runs'] * len(c['levels'])} runs"
             f" ({summary['sampler']}, objectives {', '.join(t['objectives'])}); validation:"
             f" {t['validation_runs'] * len(c['levels'])} runs on fresh draws (seed"
             f" {t['validation_seed']}).", "",
             "| gains | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    # "default" is the spec's fixed gains: the registry's, unless the summary has both
    spec_label = "spec's fixed gains" if "registry" in summary else "registry"
    for label, row in ((spec_label, summary["default"]),
                       *((("registry", summary["registry"]),) if "registry" in summary else ()),
                       (f"tuned (trial {summary['best']['trial']})", summary["best"])):
        lines.append(f"| {label} | " + " | ".join(_g(row["gains"][n]) for n in names) + " |")
    lines += ["", "| validation | success (95 % CI) | RMS error p95 (rad) |"
              " total variation of u, median (N·m) | max \\|u\\| p95 (N·m) | diverged |",
              "|---|---|---|---|---|---|"]
    rows = [(spec_label, summary["default"]["validation"]),
            *((("registry", summary["registry"]["validation"]),) if "registry" in summary
              else ()),
            ("tuned", summary["best"]["validation"])]
    rows += [(f"{label} ({', '.join(f'{k} = {v:.4g}' for k, v in row['gains'].items())})",
              row["validation"]) for label, row in summary["compared"].items()]
    rows += [(f"Pareto trial {p['trial']}", p["validation"]) for p in summary["pareto"]
             if p["validation"] is not None and p["trial"] != summary["best"]["trial"]]
    for label, v in rows:
        m = v["metrics"]
        lines.append(f"| {label} | {m['successes']}/{m['runs']} ({100 * m['success_rate']:.1f} %,"
                     f" {100 * m['success_lower']:.1f}–{100 * m['success_upper']:.1f} %) |"
                     f" {_g(m['rms_p95'])} | {_g(m['tv_u_median'])} | {_g(m['max_abs_u_p95'])}"
                     f" | {m['diverged']} |")
    return "\n".join(lines)


def study_table(summaries: dict[str, dict]) -> str:
    """One row per tune (name → its summary.json): the controller, what it was tuned for, and
    on the validation draws the success rate (95 % Wilson interval) and the median total
    variation of u of the registry's gains, of the hand-picked ``[tune.compare]`` sets, and of
    the tuned gains (the tables of docs/tuning.md and the README are this function's output)."""
    labels = sorted({k for s in summaries.values() for k in s["compared"]})

    def cell(v) -> str:
        if v is None:
            return "—"
        m = v["metrics"]
        return (f"{100 * m['success_rate']:.1f} % ({100 * m['success_lower']:.1f}–"
                f"{100 * m['success_upper']:.1f}) / {_g(m['tv_u_median'])}")
    head = ["tune", "controller", "tuned for", "registry gains", *(f"`{k}`" for k in labels),
            "tuned"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in summaries.items():
        objectives = " vs ".join(o["name"] for o in s["objectives"])
        row = [name, s["tune"]["campaign"]["controllers"][0], objectives,
               cell(s["default"]["validation"]),
               *(cell(s["compared"].get(k, {}).get("validation")) for k in labels),
               cell(s["best"]["validation"])]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)
