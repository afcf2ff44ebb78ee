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
from ftsm_fast.core.outputs import json_text
from ftsm_fast.sim.closed_loop import CONTROLLER_FAULT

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
    from ftsm_fast.sim.realism import noise_seed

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
    batch file in memory at a time, the summary accumulated as the batches pass
    (:class:`GroupSummary`; the percentiles exact, by order statistics over the files), so the
    memory does not grow with the runs. Every file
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
                group = GroupSummary(c, ci, lv)
                for start, stop, path in done[(ci, lv)]:
                    table = pq.read_table(path)
                    _check_batch(table, path, c, ci, lv, start, stop, columns, schema)
                    if writer is None:
                        schema = table.schema
                        writer = pq.ParquetWriter(tmp, schema)
                    writer.write_table(table)
                    col = {k: table[k].to_numpy() for k in SUMMARY_COLUMNS}
                    group.add(col)
                    for metric, (lo, hi) in spread.items():
                        v = col[metric][np.isfinite(col[metric]) & (col[metric] > 0)]
                        if v.size:
                            spread[metric] = [min(lo, float(v.min())), max(hi, float(v.max()))]
                    del table, col  # one batch in memory at a time

                def chunks(metric, files=tuple(p for _, _, p in done[(ci, lv)])):
                    return (pq.read_table(f, columns=[metric])[metric].to_numpy()
                            for f in files)
                groups[(ci, lv)] = group.result(chunks)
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
    from ftsm_fast.sim.plots import campaign_figures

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


def _sortable(v: np.ndarray) -> np.ndarray:
    """float64 → uint64 keys in the same order (IEEE 754: flip the sign bit of positives, every
    bit of negatives), so an order statistic can be found digit by digit."""
    bits = np.ascontiguousarray(v, dtype=np.float64).view(np.uint64)
    return np.where(bits >> np.uint64(63), ~bits, bits | np.uint64(1 << 63))


def order_statistics(chunks, ranks: list[int]) -> dict[int, float]:
    """The values of 0-based ``ranks`` among the finite values that ``chunks()`` yields (a
    callable returning an iterable of 1-D arrays, called once per pass), exactly: a radix
    selection, 16 bits of the sortable key per pass, so the memory is 65,536 counts per rank
    and a chunk, whatever the number of values (four passes)."""
    prefix = {r: (np.uint64(0), r) for r in ranks}  # rank → (key bits found, rank left in them)
    for shift in (48, 32, 16, 0):
        counts = {r: np.zeros(1 << 16, np.int64) for r in ranks}
        for v in chunks():
            keys = _sortable(v[np.isfinite(v)])
            for r, (bits, _) in prefix.items():
                high = 64 - shift - 16  # the bits fixed so far
                inside = keys if high == 0 else keys[(keys >> np.uint64(shift + 16))
                                                      == (bits >> np.uint64(shift + 16))]
                digit = ((inside >> np.uint64(shift)) & np.uint64(0xFFFF)).astype(np.int64)
                counts[r] += np.bincount(digit, minlength=1 << 16)
        for r, (bits, left) in list(prefix.items()):
            cum = np.cumsum(counts[r])
            d = int(np.searchsorted(cum, left, side="right"))
            prefix[r] = (bits | (np.uint64(d) << np.uint64(shift)),
                         left - (int(cum[d - 1]) if d else 0))
    out = {}
    for r, (key, _) in prefix.items():
        bits = np.array([key], np.uint64)
        raw = np.where(bits >> np.uint64(63), bits & ~np.uint64(1 << 63), ~bits)
        out[r] = float(raw.view(np.float64)[0])
    return out


def percentiles(chunks, n: int, ps) -> dict:
    """``np.percentile(values, p)`` for each p of ``ps`` (linear interpolation between order
    statistics) of the n finite values ``chunks()`` yields, without holding them
    (:func:`order_statistics`: one selection for every rank, four passes)."""
    where = {}
    for p in ps:
        h = (n - 1) * (p / 100)  # NumPy's virtual index, weight and lerp, operation for operation
        lo = math.floor(h)
        where[p] = (lo, min(lo + 1, n - 1), h - lo)
    x = order_statistics(chunks, sorted({r for lo, hi, _ in where.values() for r in (lo, hi)}))
    out = {}
    for p, (lo, hi, t) in where.items():
        a, b = x[lo], x[hi]
        out[p] = b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t
    return out


class GroupSummary:
    """The summary of one controller and level, accumulated batch by batch (:meth:`add`) in
    memory that does not grow with the runs: counts, maxima and the worst runs as they come;
    the percentiles at :meth:`result`, exactly, by order statistics over the group's batch files
    (``chunks(metric)``: the metric's values file by file)."""

    def __init__(self, c: Campaign, ci: int, lv: int) -> None:
        self.c, self.ci, self.lv = c, ci, lv
        self.n = self.k = self.diverged = self.faulted = 0
        self.finite = {m: 0 for m in METRICS}
        self.max = {m: -math.inf for m in METRICS}
        self.worst: list[tuple[float, int, dict]] = []  # (rms, arrival order, record)
        self.seen = 0

    def add(self, col: dict[str, np.ndarray]) -> None:
        """One batch's summary columns (:data:`SUMMARY_COLUMNS`)."""
        self.n += int(col["run"].size)
        self.k += int(col["success"].sum())
        self.diverged += int(col["diverged"].sum())
        self.faulted += int((col["reason"] == CONTROLLER_FAULT).sum())
        for metric in METRICS:
            v = col[metric][np.isfinite(col[metric])]
            self.finite[metric] += int(v.size)
            if v.size:
                self.max[metric] = max(self.max[metric], float(v.max()))
        rms = np.where(np.isfinite(col["rms_error"]), col["rms_error"], np.inf)
        ctrl = self.c.controllers[self.ci]
        for i in np.argsort(-rms, kind="stable")[:WORST]:
            self.worst.append((float(rms[i]), self.seen + int(i), {
                "run_id": f"{ctrl}/{self.lv}/{int(col['run'][i])}",
                "noise_seed": int(col["noise_seed"][i]),
                "rms_error": finite_or_none(col["rms_error"][i]),
                "reason": int(col["reason"][i]), "fault": int(col["fault"][i])}))
        self.worst = sorted(self.worst, key=lambda w: (-w[0], w[1]))[:WORST]  # stable: order
        self.seen += int(col["run"].size)

    def result(self, chunks) -> dict:
        """The group's entry of summary.json (``chunks(metric)``: see the class)."""
        lo, hi = wilson(self.k, self.n)
        entry = {"controller": self.c.controllers[self.ci], "level_index": self.lv,
                 "level": finite_or_none(self.c.levels[self.lv]), "runs": self.n,
                 "successes": self.k, "success_rate": self.k / self.n if self.n else None,
                 "wilson95": [lo, hi], "diverged": self.diverged, "faulted": self.faulted,
                 "metrics": {}}
        for metric in METRICS:
            f = self.finite[metric]
            at = percentiles(lambda m=metric: chunks(m), f, PERCENTILES) if f else {}
            entry["metrics"][metric] = {
                "finite": f, **{f"p{p}": at.get(p) for p in PERCENTILES},
                "max": self.max[metric] if f else None}
        entry["worst"] = [w[2] for w in self.worst]
        return entry


def group_summary(c: Campaign, ci: int, lv: int, col: dict[str, np.ndarray]) -> dict:
    """The summary of controller ``ci`` at level ``lv`` from its runs' columns
    (:data:`SUMMARY_COLUMNS`), all at once (:class:`GroupSummary` of one batch): success rate
    with its 95 % Wilson interval, percentiles of each metric, the worst runs with their
    seeds."""
    g = GroupSummary(c, ci, lv)
    g.add(col)
    return g.result(lambda metric: [col[metric]])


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
