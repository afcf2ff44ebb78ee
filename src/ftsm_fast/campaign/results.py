"""A campaign's results, streamed over its batch files: runs.parquet, the summary (success
rates with Wilson intervals, percentiles, worst runs) and the histograms; every batch checked to
hold exactly the runs its name says."""

from __future__ import annotations

import math
import os
from pathlib import Path
from statistics import NormalDist

import numpy as np

from ftsm_fast.campaign.batch import batch_columns
from ftsm_fast.campaign.folder import batch_files, stale_batch, unwritable, write_text
from ftsm_fast.campaign.spec import Campaign, CampaignError
from ftsm_fast.closed_loop import CONTROLLER_FAULT
from ftsm_fast.outputs import json_text

#: The number of worst runs listed per controller and level.
WORST = 5
PERCENTILES = (5, 50, 95)
#: z of a two-sided 95 % interval.
Z95 = NormalDist().inv_cdf(0.975)


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (two-sided, z = 1.96 for 95 %)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # at 0 and n successes the interval ends exactly at 0 or 1 (rounding would miss it)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (min(lo, p), max(hi, p))


#: The columns the summary reads (per controller and level).
SUMMARY_COLUMNS = ("run", "noise_seed", "success", "diverged", "reason", "fault", "rms_error",
                   "max_abs_u", "t_settle", "u_total_variation")
#: The metrics summarised by percentiles, and the two of them the histograms show.
METRICS = ("rms_error", "max_abs_u", "t_settle", "u_total_variation")
HISTOGRAMS = ("rms_error", "max_abs_u")


def _check_batch(table, path: Path, c: Campaign, ci: int, lv: int, start: int, stop: int,
                 columns: list[str], schema) -> None:
    """A batch file holds exactly the runs its name says, with the campaign's columns and
    each run's own noise seed; anything else is refused naming the file."""
    from ftsm_fast.realism import noise_seed

    if table.column_names != columns:
        missing = [k for k in columns if k not in table.column_names]
        extra = [k for k in table.column_names if k not in columns]
        raise stale_batch(path, f"does not have a batch's columns (missing {missing[:5]},"
                                 f" unexpected {extra[:5]})")
    if schema is not None and not table.schema.equals(schema):
        raise stale_batch(path, "has another column type than the other batch files")
    runs = np.arange(start, stop)
    if table.num_rows != stop - start or \
            set(table["controller"].unique().to_pylist()) != {c.controllers[ci]} or \
            not np.array_equal(table["level_index"].to_numpy(), np.full(stop - start, lv)) or \
            not np.array_equal(table["run"].to_numpy(), runs):
        raise stale_batch(path, f"does not hold the runs its name says (controller"
                                 f" {c.controllers[ci]}, level {lv}, runs {start}…{stop - 1};"
                                 " a copy of another batch?)")
    seeds = table["noise_seed"].to_numpy()
    for run, recorded in zip(runs.tolist(), seeds.tolist(), strict=True):
        if recorded != noise_seed(c.seed, run):
            raise stale_batch(path, f"run {run} has noise seed {recorded}, not the seed"
                                     f" {noise_seed(c.seed, run)} that seed {c.seed} gives it")


def finish(c: Campaign, out: Path) -> dict:
    """runs.parquet, summary.json and the figures from the batches in ``out``, streamed: one
    batch file and one (controller, level) of summary columns in memory at a time. Every file
    is checked first (:func:`batch_files`, :func:`_check_batch`) and every run of the campaign
    must be there exactly once."""
    import pyarrow.parquet as pq

    done = batch_files(out / "batches", c)
    for ci, ctrl in enumerate(c.controllers):
        for lv in range(len(c.levels)):
            edge = 0
            for start, stop, _ in [*done.get((ci, lv), []), (c.runs, c.runs, None)]:
                if start > edge:
                    raise CampaignError(f"{out}: runs {edge}…{start - 1} of {ctrl} at level"
                                        f" {lv} are not written; rerun the same command to"
                                        " compute them")
                edge = stop
    columns = batch_columns(c)
    tmp = out / "runs.parquet.tmp"
    writer, schema, groups = None, None, {}
    spread = {m: [math.inf, -math.inf] for m in HISTOGRAMS}  # of the finite values > 0
    try:
        # runs.parquet sorted by controller name, level and run
        for ci in sorted(range(len(c.controllers)), key=lambda i: c.controllers[i]):
            for lv in range(len(c.levels)):
                parts = []
                for start, stop, path in done[(ci, lv)]:
                    table = pq.read_table(path)
                    _check_batch(table, path, c, ci, lv, start, stop, columns, schema)
                    if writer is None:
                        schema = table.schema
                        writer = pq.ParquetWriter(tmp, schema)
                    writer.write_table(table)
                    parts.append({k: table[k].to_numpy() for k in SUMMARY_COLUMNS})
                col = {k: np.concatenate([p[k] for p in parts]) for k in SUMMARY_COLUMNS}
                groups[(ci, lv)] = group_summary(c, ci, lv, col)
                for metric, (lo, hi) in spread.items():
                    v = col[metric][np.isfinite(col[metric]) & (col[metric] > 0)]
                    if v.size:
                        spread[metric] = [min(lo, float(v.min())), max(hi, float(v.max()))]
        writer.close()
        os.replace(tmp, out / "runs.parquet")
        summary = {"campaign": c.to_dict(), "total_runs": c.total_runs,
                   "success": "reason = 1 (ran to the end) and rms_error < success_rms",
                   "groups": [groups[(ci, lv)] for ci in range(len(c.controllers))
                              for lv in range(len(c.levels))]}
        write_text(out / "summary.json", json_text(summary, allow_nan=False))
        write_text(out / "summary.md", summary_markdown(summary) + "\n")
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise unwritable(out / "runs.parquet", exc) from None
    from ftsm_fast.plots import campaign_figures

    summary["figures"] = campaign_figures(summary, histograms(c, done, spread), out)
    return summary


def histograms(c: Campaign, done: dict, spread: dict) -> dict:
    """Per metric of :data:`HISTOGRAMS`: (bin edges, {controller: (counts, finite runs)}),
    counted over all levels file by file (a second pass: the edges span every finite value
    > 0 of the campaign, on a log scale for the RMS error)."""
    import pyarrow.parquet as pq

    out = {}
    for metric, (lo, hi) in spread.items():
        if not lo <= hi:
            edges = None
        elif metric == "rms_error":  # (lo > 0: the values counted are)
            edges = np.geomspace(lo, hi * 1.0001, 41) if hi > lo else \
                np.geomspace(lo / 1.1, lo * 1.1, 41)
        else:
            edges = np.linspace(lo, hi, 41) if hi > lo else np.linspace(lo - 0.5, hi + 0.5, 41)
        out[metric] = (edges, {})
    for ci, ctrl in enumerate(c.controllers):
        counts = {m: [np.zeros(40, np.int64), 0] for m in HISTOGRAMS}
        for lv in range(len(c.levels)):
            for _, _, path in done[(ci, lv)]:
                table = pq.read_table(path, columns=list(HISTOGRAMS))
                for metric in HISTOGRAMS:
                    v = table[metric].to_numpy()
                    v = v[np.isfinite(v)]
                    counts[metric][1] += v.size
                    edges = out[metric][0]
                    if edges is not None:
                        counts[metric][0] += np.histogram(v, bins=edges)[0]
        for metric in HISTOGRAMS:
            out[metric][1][ctrl] = tuple(counts[metric])
    return out


def finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def group_summary(c: Campaign, ci: int, lv: int, col: dict[str, np.ndarray]) -> dict:
    """The summary of controller ``ci`` at level ``lv`` from its runs' columns
    (:data:`SUMMARY_COLUMNS`): success rate with its 95 % Wilson interval, percentiles of each
    metric, the worst runs with their seeds."""
    ctrl = c.controllers[ci]
    n, k = int(col["run"].size), int(col["success"].sum())
    lo, hi = wilson(k, n)
    entry = {"controller": ctrl, "level_index": lv, "level": finite_or_none(c.levels[lv]),
             "runs": n, "successes": k, "success_rate": k / n if n else None, "wilson95": [lo, hi],
             "diverged": int(col["diverged"].sum()),
             "faulted": int((col["reason"] == CONTROLLER_FAULT).sum()), "metrics": {}}
    for metric in METRICS:
        v = col[metric][np.isfinite(col[metric])]
        entry["metrics"][metric] = {
            "finite": int(v.size),
            **{f"p{p}": (float(np.percentile(v, p)) if v.size else None) for p in PERCENTILES},
            "max": float(v.max()) if v.size else None}
    rms = np.where(np.isfinite(col["rms_error"]), col["rms_error"], np.inf)
    worst = np.argsort(-rms, kind="stable")[:WORST]
    entry["worst"] = [{"run_id": f"{ctrl}/{lv}/{int(col['run'][i])}",
                       "noise_seed": int(col["noise_seed"][i]),
                       "rms_error": finite_or_none(col["rms_error"][i]),
                       "reason": int(col["reason"][i]), "fault": int(col["fault"][i])}
                      for i in worst]
    return entry


def summary_markdown(summary: dict) -> str:
    """The summary as a Markdown table: one row per controller and level."""
    c = summary["campaign"]
    level = c["sweep_field"] or "level"

    def g3(x) -> str:
        return "—" if x is None else f"{x:.3g}"

    lines = [f"| controller | {level} | successes | success rate (95 % CI) | RMS error p50 / p95"
             " (rad) | max \\|u\\| p50 (N·m) | total variation of u p50 (N·m) | diverged |"
             " faulted |", "|---|---|---|---|---|---|---|---|---|"]
    for g in summary["groups"]:
        lo, hi = g["wilson95"]
        met = g["metrics"]
        rms = met["rms_error"]
        lines.append(f"| {g['controller']} | {g3(g['level'])} | {g['successes']}/{g['runs']} |"
                     f" {100 * g['success_rate']:.1f} % ({100 * lo:.1f}–{100 * hi:.1f} %) |"
                     f" {g3(rms['p50'])} / {g3(rms['p95'])} | {g3(met['max_abs_u']['p50'])} |"
                     f" {g3(met['u_total_variation']['p50'])} | {g['diverged']} |"
                     f" {g['faulted']} |")
    return "\n".join(lines)
