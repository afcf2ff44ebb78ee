"""Monte-Carlo robustness campaigns: a spec (TOML) of controllers × sweep levels × runs, executed
as batches of compiled runs on Dask, streamed to Parquet, summarised with confidence intervals.

* Spec: :func:`load_campaign` validates every field before any work (README "Campaigns").
* Randomness: run i draws its plant and its noise from (seed, i) alone
  (:func:`ftsm_fast.realism.run_seeds`), the same for every controller and sweep level, so the
  controllers and the levels meet the same draws, and the table does not depend on workers,
  batch sizes or resumption.
* Engine: Dask distributed, a ``LocalCluster`` (one single-threaded worker process per core)
  unless a scheduler address is given. A task is a batch of runs inside one compiled call; the
  batch size comes from a measured run. The client warms Numba's cache before it fans out, and
  each worker process loads it under a machine-wide file lock, since several processes writing
  one cache at once can crash Numba (numba issues 4807, 10128).
* Nothing lost: each finished batch is written (atomically) to ``DIR/batches/`` as it completes;
  a rerun of the same spec into the same folder skips the runs already written. Tasks of a
  killed worker are recomputed by Dask.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from statistics import NormalDist

import numpy as np

from ftsm_fast.closed_loop import CONTROLLER_FAULT, DIVERGED, DONE
from ftsm_fast.realism import (
    DISTRIBUTIONS,
    RealismError,
    draw_parameters,
    realism,
    run_seeds,
    spread_table,
)
from ftsm_fast.scenarios import SCENARIOS, run_settings, sample_count
from ftsm_fast.validation import SpecError, check_table, integer, number, read_toml, shown

FIELDS = ("model", "scenario", "plant", "controllers", "runs", "seed", "duration", "rate",
          "substeps", "success_rms", "reach_tol", "uncertainty", "realism", "sweep", "gains",
          "track")
REALISM_FIELDS = ("torque_limit", "lag", "noise_q", "noise_qd", "quantization", "delay",
                  "velocity", "failure_joint", "failure_time", "detection_delay")
#: Realism options a sweep cannot take (not numbers on a scale).
NOT_SWEPT = ("distribution", "torque_limit", "velocity", "failure_joint")
#: Realism options that are integers.
INTEGER_OPTIONS = ("delay", "failure_joint")
#: Defaults of the optional fields (a campaign's runs are 5 s at 1 kHz unless it says).
DEFAULTS = dict(model="arm3", plant=None, seed=0, duration=5.0, rate=1000.0, substeps=1)
MAX_RUNS = 10_000_000
#: The fewest samples per run a campaign accepts (its metrics are over the second half).
MIN_SAMPLES = 10
#: Target seconds of compute per task (Dask's own cost per task is 0.2–1 ms).
TASK_SECONDS = 2.0
#: The number of worst runs listed per controller and level.
WORST = 5
PERCENTILES = (5, 50, 95)
#: z of a two-sided 95 % interval.
Z95 = NormalDist().inv_cdf(0.975)


class CampaignError(SpecError):
    """A campaign spec or folder that cannot be run (the message names the file and field)."""


@dataclasses.dataclass(frozen=True)
class Campaign:
    """A validated campaign spec (:func:`load_campaign`); JSON-able by :meth:`to_dict`."""

    model: str
    scenario: str
    plant: str | None
    controllers: tuple[str, ...]
    runs: int
    seed: int
    duration: float
    rate: float
    substeps: int
    success_rms: float
    reach_tol: float
    uncertainty: dict           # parameter (or "masses") → spread; "distribution", "payload"
    realism: dict               # REALISM_FIELDS given
    sweep_field: str | None     # "uncertainty.<name>" or "realism.<option>"
    levels: tuple[float, ...]   # the swept values ((nan,) without a sweep)
    gains: dict                 # controller → gain overrides
    track: dict                 # amp, omega, home of scenario track
    model_sha256: str = ""      # of the model's manifest.json: a rebuilt model is another one

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["levels"] = [None if math.isnan(v) else v for v in self.levels]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Campaign:
        d = dict(d)
        d["controllers"] = tuple(d["controllers"])
        d["levels"] = tuple(math.nan if v is None else float(v) for v in d["levels"])
        return cls(**d)

    def at_level(self, level: int) -> tuple[dict, dict]:
        """(uncertainty, realism) of sweep level ``level`` (index into ``levels``)."""
        unc, real = dict(self.uncertainty), dict(self.realism)
        if self.sweep_field is not None:
            table, key = self.sweep_field.split(".", 1)
            value = self.levels[level]
            (unc if table == "uncertainty" else real)[key] = \
                int(value) if key in INTEGER_OPTIONS else value
        return unc, real

    @property
    def total_runs(self) -> int:
        return len(self.controllers) * len(self.levels) * self.runs


def _where(source: str, field: str) -> str:
    return f"{source}: field '{field}'"


def _int(source: str, field: str, value, low: int, high: int) -> int:
    return integer(_where(source, field), value, low, high, error=CampaignError)


def _positive(source: str, field: str, value) -> float:
    return number(_where(source, field), value, kind="positive", error=CampaignError)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign spec (TOML); every error names the file and the field."""
    path = Path(path)
    if path.is_dir():
        raise CampaignError(f"{path}: is a folder, not a campaign spec (a .toml file)")
    if not path.is_file():
        raise CampaignError(f"{path}: no such campaign spec")
    return campaign_from_dict(read_toml(path, "a campaign spec"), str(path))


def campaign_from_dict(data: dict, source: str) -> Campaign:
    """Validate a parsed spec (``source`` names it in errors), the model's side included: its
    controllers apply to the scenario, its parameters, every level's realism and spreads."""
    from ftsm_fast.experiments import scenario_for, scenario_gains, split_realism
    from ftsm_fast.loader import load_model

    check_table(source, data, FIELDS)
    for field in ("scenario", "controllers", "runs", "success_rms"):
        if field not in data:
            raise CampaignError(f"{_where(source, field)} is required")
    d = {**DEFAULTS, **data}
    if not isinstance(d["model"], str) or not d["model"]:
        raise CampaignError(f"{_where(source, 'model')} must be a model name or folder")
    scenario = d["scenario"]
    if scenario not in (*SCENARIOS, "track"):
        raise CampaignError(f"{_where(source, 'scenario')} = {scenario!r}: one of"
                            f" {', '.join(SCENARIOS)}, track")
    if d["plant"] is not None and d["plant"] not in ("paper", "locked", "free"):
        raise CampaignError(f"{_where(source, 'plant')} = {d['plant']!r}: paper, locked or free")
    ctrls = d["controllers"]
    if not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) for c in ctrls) \
            or len(set(ctrls)) != len(ctrls):
        raise CampaignError(f"{_where(source, 'controllers')} must be a non-empty list of"
                            f" distinct step kernel names, got {ctrls!r}")
    runs = _int(source, "runs", d["runs"], 1, MAX_RUNS)
    seed = _int(source, "seed", d["seed"], 0, 2**32 - 1)
    try:
        settings = run_settings(d["rate"], d["substeps"], d["duration"])
    except ValueError as exc:
        raise CampaignError(f"{source}: {exc}") from None
    samples = sample_count(settings["duration"], settings["rate"])
    if samples < MIN_SAMPLES:
        raise CampaignError(f"{source}: fields 'duration' and 'rate': {samples} samples per run;"
                            f" a run's metrics (RMS error over its second half) need at least"
                            f" {MIN_SAMPLES}")
    success = _positive(source, "success_rms", d["success_rms"])
    reach = _positive(source, "reach_tol", d.get("reach_tol", success))
    unc = d.get("uncertainty", {})
    check_table(f"{source}: table [uncertainty]", unc, tuple(unc) if isinstance(unc, dict)
                else ())
    unc = dict(unc)
    unc.setdefault("distribution", "uniform")
    unc.setdefault("payload", 0.0)
    real = d.get("realism", {})
    check_table(f"{source}: table [realism]", real, REALISM_FIELDS)
    gains = d.get("gains", {})
    check_table(f"{source}: table [gains]", gains, tuple(ctrls))
    for c, g in gains.items():
        check_table(f"{source}: table [gains.{c}]", g, tuple(g) if isinstance(g, dict) else ())
    track = d.get("track", {})
    check_table(f"{source}: table [track]", track, ("amp", "omega", "home"))
    if track and scenario != "track":
        raise CampaignError(f"{source}: table [track] applies to scenario 'track' only")
    sweep_field, levels = None, (math.nan,)
    if "sweep" in d:
        sweep = d["sweep"]
        check_table(f"{source}: table [sweep]", sweep, ("field", "levels"))
        sweep_field = sweep.get("field")
        table, _, key = str(sweep_field).partition(".")
        if table not in ("uncertainty", "realism") or not key or \
                (table == "realism" and key not in REALISM_FIELDS) or key in NOT_SWEPT:
            swept = ", ".join(k for k in REALISM_FIELDS if k not in NOT_SWEPT)
            raise CampaignError(f"{source}: table [sweep]: field 'field' = {sweep_field!r}:"
                                " 'uncertainty.<parameter>', 'uncertainty.masses',"
                                f" 'uncertainty.payload' or 'realism.<{swept}>'")
        raw = sweep.get("levels")
        if not isinstance(raw, list) or not raw:
            raise CampaignError(f"{source}: table [sweep]: field 'levels' must be a non-empty"
                                f" list of distinct numbers, got {shown(raw)}")
        values = [number(f"{source}: table [sweep]: field 'levels' entry {k + 1}", v,
                         error=CampaignError) for k, v in enumerate(raw)]
        if len(set(values)) != len(values):
            raise CampaignError(f"{source}: table [sweep]: field 'levels' repeats a level:"
                                f" {shown(raw)}")
        if key in INTEGER_OPTIONS and any(v != int(v) for v in values):
            raise CampaignError(f"{source}: table [sweep]: field 'levels' of {sweep_field}"
                                f" must be integers, got {shown(raw)}")
        given = d.get(table, {})
        if isinstance(given, dict) and key in given:
            raise CampaignError(f"{source}: table [{table}]: field '{key}' is swept by [sweep];"
                                " give it in one place only")
        levels = tuple(values)
    campaign = Campaign(
        model=d["model"], scenario=scenario, plant=d["plant"], controllers=tuple(ctrls),
        runs=runs, seed=seed, duration=settings["duration"], rate=settings["rate"],
        substeps=settings["substeps"], success_rms=success, reach_tol=reach, uncertainty=unc,
        realism=dict(real), sweep_field=sweep_field, levels=levels,
        gains={c: dict(g) for c, g in gains.items()}, track=dict(track))
    # the model's side: everything a task would meet, checked once here
    try:
        model = load_model(campaign.model)
        campaign = dataclasses.replace(campaign, model_sha256=manifest_sha256(model))
        sc = scenario_for(model, scenario, campaign.track or None)
        for c in campaign.controllers:
            scenario_gains(model, c, sc, campaign.gains.get(c))
        for i in range(len(levels)):
            u, r = campaign.at_level(i)
            where = f"{source}: level {i + 1} ({_level_text(campaign, i)})"
            try:
                _plant_table(model, u, where)
                sensors, _, _ = split_realism(model, sc, r, campaign.duration, campaign.plant,
                                              campaign.rate)
                realism(model, **sensors)
            except RealismError as exc:
                raise CampaignError(f"{where}: {exc}") from None
    except (ValueError, KeyError) as exc:
        if isinstance(exc, CampaignError):
            raise
        raise CampaignError(f"{source}: {exc}") from None
    return campaign


def manifest_sha256(model) -> str:
    """The hash of a loaded model's manifest.json (which hashes every generated file)."""
    return hashlib.sha256((model.folder / "manifest.json").read_bytes()).hexdigest()


def _level_text(c: Campaign, level: int) -> str:
    return "no sweep" if c.sweep_field is None else f"{c.sweep_field} = {c.levels[level]:g}"


def _plant_table(model, unc: dict, source: str) -> tuple[dict, str, float]:
    """(spread table, distribution, payload) of an uncertainty table."""
    dist = unc.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise RealismError(f"[uncertainty] distribution = {dist!r} must be one of"
                           f" {', '.join(DISTRIBUTIONS)}")
    payload = number("[uncertainty] payload (kg)", unc.get("payload", 0.0), low=0.0,
                     high=1e4, error=RealismError)
    spreads = {k: v for k, v in unc.items() if k not in ("distribution", "payload")}
    return spread_table(model, spreads, dist, "[uncertainty]"), dist, float(payload)


# ---------------------------------------------------------------- one batch (runs on a worker)

@functools.lru_cache(maxsize=8)
def _model(name: str):
    from ftsm_fast.loader import load_model

    return load_model(name)


def draw_plants(c: Campaign, level: int, runs: range) -> tuple[np.ndarray, np.ndarray]:
    """(plant parameters (R, P), noise seeds (R,)) of the runs ``runs`` of level ``level``."""
    model = _model(c.model)
    unc, _ = c.at_level(level)
    table, dist, payload = _plant_table(model, unc, "[uncertainty]")
    params, seeds = [], []
    for i in runs:
        rng, noise_seed = run_seeds(c.seed, i)
        params.append(draw_parameters(model, table, dist, rng, payload))
        seeds.append(noise_seed)
    return np.array(params).reshape(len(runs), len(model.param_names)), \
        np.array(seeds, np.int64)


_WARM: list[bool] = []


def _warm_numba(c: Campaign) -> None:
    """Compile (or load from Numba's cache) this process's loop once, under a machine-wide
    file lock, so that no two processes write the cache at once."""
    if _WARM:
        return
    lock_path = Path(tempfile.gettempdir()) / "ftsm-fast-numba.lock"
    with open(lock_path, "a") as lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)
        except ImportError:  # no POSIX locks (Windows): warm without one
            pass
        _simulate(c, 0, c.controllers[0], range(1))  # one whole run: its types are the task's
    _WARM.append(True)


def _simulate(c: Campaign, level: int, controller: str, runs: range):
    from ftsm_fast.experiments import simulate_batch

    params, seeds = draw_plants(c, level, runs)
    _, real = c.at_level(level)
    result = simulate_batch(
        c.scenario, plant_params=params, model=c.model, controller=controller,
        plant=c.plant, rate=c.rate, substeps=c.substeps,
        duration=c.duration, threads=1,
        track_options=c.track or None, realism=real, seeds=seeds,
        gains=c.gains.get(controller), reach_tol=c.reach_tol)
    return params, seeds, result


def run_batch(spec: dict, ci: int, level: int, start: int, stop: int) -> dict:
    """Runs start…stop−1 of controller ``ci`` at sweep level ``level``: one row per run (the
    columns of README "Campaigns"), as a dict of NumPy arrays. Runs on a Dask worker."""
    c = Campaign.from_dict(spec)
    _warm_numba(c)
    model = _model(c.model)
    controller = c.controllers[ci]
    t0 = time.perf_counter()
    params, seeds, res = _simulate(c, level, controller, range(start, stop))
    wall = (time.perf_counter() - t0) / max(stop - start, 1)
    count = stop - start
    rms = np.sqrt(np.mean(res.rms_error ** 2, axis=1))
    success = (res.reason == DONE) & (rms < c.success_rms)
    cols = {
        "controller": np.array([controller] * count, dtype=object),
        "level_index": np.full(count, level, np.int32),
        "level": np.full(count, c.levels[level]),
        "run": np.arange(start, stop, dtype=np.int64),
        "noise_seed": seeds,
        "success": success,
        "diverged": res.reason == DIVERGED,
        "fault": res.fault.astype(np.int16),
        "reason": res.reason.astype(np.int8),
        "samples": res.samples,
        "rms_error": rms,
    }
    from ftsm_fast.experiments import scenario_for

    sc = scenario_for(model, c.scenario, c.track or None)
    ref = range(model.m) if sc.free else model.active
    for j, joint in enumerate(ref):
        cols[f"rms_error_q{joint + 1}"] = res.rms_error[:, j]
    cols["max_abs_u"] = res.max_abs_u.max(axis=1)
    cols["t_reach"] = res.t_reach
    cols["u_total_variation"] = res.u_total_variation.sum(axis=1)
    cols["wall_s"] = np.full(count, wall)
    for p, name in enumerate(model.param_names):
        cols[f"param_{name}"] = params[:, p]
    return cols


# ---------------------------------------------------------------- the campaign (client side)

#: A batch file's name: controller index, level index, runs start…stop−1 (client-written only).
BATCH_NAME = re.compile(r"c(\d{3})-l(\d{3})-r(\d{9})-(\d{9})\.parquet")
#: The key, in a batch file's Parquet metadata, of the hash of the campaign it was computed for.
BATCH_KEY = b"ftsm_fast.campaign_sha256"


def _batch_name(ci: int, level: int, start: int, stop: int) -> str:
    return f"c{ci:03d}-l{level:03d}-r{start:09d}-{stop:09d}.parquet"


def campaign_sha256(c: Campaign) -> str:
    """The hash of a campaign's spec (its model's manifest hash included): every batch file
    carries the hash of the campaign that computed it."""
    text = json.dumps(c.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _stale_batch(path: Path, why: str) -> CampaignError:
    return CampaignError(f"{path}: {why}; this folder's batches must be the campaign's own:"
                         " move the file out of batches/ (rerunning the same command then"
                         " recomputes its runs)")


def batch_files(batches: Path, c: Campaign) -> dict[tuple[int, int], list[tuple[int, int, Path]]]:
    """The batch files written so far, by (controller index, level index): sorted
    (start, stop, path) ranges (ranges, not sets of runs: the client's memory does not grow with
    the campaign). Every file must be one of this campaign's: its name a batch name within the
    campaign's controllers, levels and runs, its metadata the campaign's hash, its runs
    overlapping no other file's; anything else is refused naming the file. Files left by a
    write that was killed (``*.parquet.tmp``) are removed; names starting with '.' are left."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    digest = campaign_sha256(c).encode()
    done: dict[tuple[int, int], list[tuple[int, int, Path]]] = {}
    for f in sorted(batches.iterdir()):
        if f.name.startswith("."):
            continue
        if f.name.endswith(".parquet.tmp") and BATCH_NAME.fullmatch(f.name[:-4]):
            f.unlink()  # half-written by a killed client (the folder's lock is ours)
            continue
        match = BATCH_NAME.fullmatch(f.name)
        if match is None or not f.is_file():
            raise _stale_batch(f, "not a batch file (expected a file named"
                                  " cNNN-lNNN-rNNNNNNNNN-NNNNNNNNN.parquet, written by the"
                                  " campaign itself)")
        ci, lv, start, stop = (int(x) for x in match.groups())
        if ci >= len(c.controllers) or lv >= len(c.levels) or not start < stop <= c.runs:
            raise _stale_batch(f, f"names runs outside this campaign ({len(c.controllers)}"
                                  f" controllers, {len(c.levels)} levels, {c.runs} runs)")
        try:
            meta = pq.read_schema(f).metadata or {}
        except (OSError, pa.ArrowException) as exc:
            raise _stale_batch(f, f"not a readable Parquet file ({str(exc)[:120]})") from None
        if meta.get(BATCH_KEY) != digest:
            raise _stale_batch(f, "was computed for another campaign (its metadata holds"
                                  " another spec's hash, or none)")
        done.setdefault((ci, lv), []).append((start, stop, f))
    for ranges in done.values():
        ranges.sort()
        for (_, stop, f), (start, _, g) in zip(ranges, ranges[1:], strict=False):
            if start < stop:
                raise _stale_batch(g, f"its runs overlap those of {f.name}")
    return done


def _count(done: dict) -> int:
    return sum(stop - start for ranges in done.values() for start, stop, _ in ranges)


def _pending(c: Campaign, done: dict, batch: int):
    """(controller, level, start, stop) of every batch still to run, lazily: the gaps between
    the written ranges of each (controller, level), in pieces of at most ``batch`` runs."""
    for ci in range(len(c.controllers)):
        for lv in range(len(c.levels)):
            edge = 0
            for start, stop, _ in [*done.get((ci, lv), []), (c.runs, c.runs, None)]:
                for i in range(edge, start, batch):
                    yield ci, lv, i, min(i + batch, start)
                edge = max(edge, stop)


def _unwritable(path: Path, exc: OSError) -> CampaignError:
    return CampaignError(f"{path.parent}: cannot write {path.name} ({exc.strerror or exc});"
                         " every batch finished before is kept: make room and rerun the same"
                         " command to resume")


def _write_table(table, path: Path) -> None:
    """Write a table atomically (a crash leaves no half-written file under the final name); a
    full disk or another write error is a CampaignError naming the folder."""
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _unwritable(path, exc) from None


def _batch_table(cols: dict, digest: str):
    """A batch's rows as a table carrying the hash of its campaign."""
    import pyarrow as pa

    return pa.table(cols).replace_schema_metadata({BATCH_KEY: digest.encode()})


class Progress:
    """Runs done / total, runs per second and ETA on stderr; quiet when it is not a terminal."""

    def __init__(self, total: int, done: int, stream=None):
        self.total, self.done, self.new = total, done, 0
        self.stream = sys.stderr if stream is None else stream
        self.on = getattr(self.stream, "isatty", lambda: False)()
        self.t0 = time.perf_counter()

    def add(self, runs: int) -> None:
        self.done += runs
        self.new += runs
        if not self.on:
            return
        rate = self.new / max(time.perf_counter() - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        self.stream.write(f"\rcampaign: {self.done}/{self.total} runs, {rate:.1f} runs/s,"
                          f" ETA {eta:.0f} s   ")
        self.stream.flush()

    def close(self) -> None:
        if self.on:
            self.stream.write("\n")


@contextlib.contextmanager
def _locked(out: Path):
    """Hold ``out``'s lock for the whole campaign: a second campaign into the same folder is
    refused at once, instead of writing overlapping batches (released by the kernel if this
    process dies)."""
    import fcntl

    with open(out / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignError(f"{out}: another campaign is running into this folder (it holds"
                                f" {out / '.lock'}); wait for it to finish, or give another"
                                " --out") from None
        yield


def run_campaign(c: Campaign, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, batch_size: int | None = None,
                 progress: bool = True,
                 on_batch: Callable[[int], None] | None = None) -> dict:
    """Run (or resume) campaign ``c`` into folder ``out``; returns the summary.

    Parameters
    ----------
    c : Campaign
    out : path
        ``out/spec.json`` (the campaign), ``out/batches/*.parquet`` (written as batches finish,
        each carrying the campaign's hash), then ``runs.parquet``, ``summary.json`` and the
        figures. A folder holding another campaign, a batch file of another campaign, or a
        folder another campaign is running into, is refused.
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``) instead of a local cluster.
    batch_size : int, optional
        Runs per task (default: from a measured run, about TASK_SECONDS of work per task, and
        at least 4 tasks per worker).
    on_batch : callable, optional
        Called with the number of batches written so far after each one (tests interrupt a
        campaign with it).
    """
    out = Path(out)
    batches = out / "batches"
    try:
        batches.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _unwritable(batches, exc) from None
    with _locked(out):
        spec_file = out / "spec.json"
        spec = c.to_dict()
        if spec_file.exists():
            before = read_spec(out)
            now = json.loads(json.dumps(spec))
            changed = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
            if changed:
                raise CampaignError(f"{out} holds another campaign (its spec.json differs in"
                                    f" {', '.join(changed)}); give another --out or remove the"
                                    " folder")
        else:
            try:
                _write_text(spec_file, json.dumps(spec, indent=1) + "\n")
            except OSError as exc:
                raise _unwritable(spec_file, exc) from None
        done = batch_files(batches, c)
        written = _count(done)
        bar = Progress(c.total_runs, written, None if progress else open(os.devnull, "w"))
        t0 = time.perf_counter()
        timing = {"runs_executed": c.total_runs - written, "warm_workers_s": 0.0}
        if written < c.total_runs:
            _execute(c, spec, batches, done, workers, scheduler, batch_size, bar, on_batch,
                     timing)
        bar.close()
        t1 = time.perf_counter()
        summary = finish(c, out)
    # measured here, not part of summary.json: what this call cost
    summary["timing"] = dict(timing, execute_s=t1 - t0, finish_s=time.perf_counter() - t1)
    return summary


def _write_text(path: Path, text: str) -> None:
    """Write a text file atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


#: Seconds to connect to a scheduler, and to wait for its first worker.
CONNECT_TIMEOUT, WORKER_TIMEOUT = 10.0, 60.0


def check_scheduler_address(address: str) -> None:
    """A scheduler address must read PROTOCOL://HOST:PORT (tcp, tls), PORT in 1..65535."""
    import re

    m = re.fullmatch(r"(tcp|tls)://([^\s:/]+|\[[0-9a-fA-F:]+\]):(\d+)", address or "")
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise CampaignError(f"--scheduler {address!r}: expected tcp://HOST:PORT with PORT in"
                            " 1..65535 (the address 'dask scheduler' prints)")


def _max_rss_mib() -> float:
    """This process's peak resident memory, MiB (Linux reports KiB, macOS bytes)."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (2**20 if sys.platform == "darwin" else 2**10)


def _warm_worker(spec: dict) -> None:
    _warm_numba(Campaign.from_dict(spec))


def _execute(c, spec, batches, done, workers, scheduler, batch_size, bar, on_batch,
             timing) -> None:
    from distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        check_scheduler_address(scheduler)
    _warm_numba(c)  # the client compiles first: the workers then only read the cache
    t0 = time.perf_counter()
    _simulate(c, 0, c.controllers[0], range(1))
    per_run = time.perf_counter() - t0
    # the workers get the model's folder as an absolute path: they may run elsewhere
    spec = dict(spec, model=str(_model(c.model).folder.resolve())) \
        if not _model(c.model).builtin else spec
    cluster = None
    if scheduler is None:
        workers = workers or os.cpu_count() or 1
        import logging

        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    try:
        try:
            client = Client(cluster if cluster is not None else scheduler,
                            timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect"
                                f" ({str(exc).splitlines()[0]})") from None
        with client:
            try:
                client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except TimeoutError:
                raise CampaignError(f"--scheduler {scheduler}: no worker joined within"
                                    f" {WORKER_TIMEOUT:g} s (start one: dask worker"
                                    f" {scheduler})") from None
            t0 = time.perf_counter()
            # every worker loads the compiled loop once, now (one at a time per machine)
            client.run(_warm_worker, spec)
            timing["warm_workers_s"] = time.perf_counter() - t0
            slots = max(sum(client.nthreads().values()), 1)
            todo = c.total_runs - _count(done)
            batch = batch_size or max(1, min(math.ceil(TASK_SECONDS / max(per_run, 1e-6)),
                                             math.ceil(todo / (4 * slots))))
            tasks = _pending(c, done, batch)
            pending = as_completed()
            keys = {}

            def submit() -> bool:
                task = next(tasks, None)
                if task is None:
                    return False
                fut = client.submit(run_batch, spec, *task, pure=False)
                keys[fut.key] = task
                pending.add(fut)
                return True

            for _ in range(4 * slots):  # large campaigns go in pieces, not all at once
                if not submit():
                    break
            count = 0
            digest = campaign_sha256(c)
            for fut in pending:
                task = keys.pop(fut.key)
                _write_table(_batch_table(fut.result(), digest), batches / _batch_name(*task))
                fut.release()
                count += 1
                bar.add(task[3] - task[2])
                if on_batch is not None:
                    on_batch(count)
                submit()
            timing["worker_max_rss_mib"] = max(client.run(_max_rss_mib).values())
    finally:
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------- results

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


def batch_columns(c: Campaign) -> list[str]:
    """The columns of a batch file and of runs.parquet, in order (README "Campaigns")."""
    from ftsm_fast.experiments import scenario_for

    model = _model(c.model)
    sc = scenario_for(model, c.scenario, c.track or None)
    ref = range(model.m) if sc.free else model.active
    return ["controller", "level_index", "level", "run", "noise_seed", "success", "diverged",
            "fault", "reason", "samples", "rms_error",
            *(f"rms_error_q{j + 1}" for j in ref), "max_abs_u", "t_reach",
            "u_total_variation", "wall_s", *(f"param_{p}" for p in model.param_names)]


#: The columns the summary reads (per controller and level).
SUMMARY_COLUMNS = ("run", "noise_seed", "success", "diverged", "reason", "fault", "rms_error",
                   "max_abs_u", "t_reach", "u_total_variation")
#: The metrics summarised by percentiles, and the two of them the histograms show.
METRICS = ("rms_error", "max_abs_u", "t_reach", "u_total_variation")
HISTOGRAMS = ("rms_error", "max_abs_u")


def _check_batch(table, path: Path, c: Campaign, ci: int, lv: int, start: int, stop: int,
                 columns: list[str], schema) -> None:
    """A batch file holds exactly the runs its name says, with the campaign's columns and
    each run's own noise seed; anything else is refused naming the file."""
    from ftsm_fast.realism import noise_seed

    if table.column_names != columns:
        missing = [k for k in columns if k not in table.column_names]
        extra = [k for k in table.column_names if k not in columns]
        raise _stale_batch(path, f"does not have a batch's columns (missing {missing[:5]},"
                                 f" unexpected {extra[:5]})")
    if schema is not None and not table.schema.equals(schema):
        raise _stale_batch(path, "has another column type than the other batch files")
    runs = np.arange(start, stop)
    if table.num_rows != stop - start or \
            set(table["controller"].unique().to_pylist()) != {c.controllers[ci]} or \
            not np.array_equal(table["level_index"].to_numpy(), np.full(stop - start, lv)) or \
            not np.array_equal(table["run"].to_numpy(), runs):
        raise _stale_batch(path, f"does not hold the runs its name says (controller"
                                 f" {c.controllers[ci]}, level {lv}, runs {start}…{stop - 1};"
                                 " a copy of another batch?)")
    seeds = table["noise_seed"].to_numpy()
    for run, recorded in zip(runs.tolist(), seeds.tolist(), strict=True):
        if recorded != noise_seed(c.seed, run):
            raise _stale_batch(path, f"run {run} has noise seed {recorded}, not the seed"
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
        _write_text(out / "summary.json", json.dumps(summary, indent=1, allow_nan=False) + "\n")
        _write_text(out / "summary.md", summary_markdown(summary) + "\n")
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _unwritable(out / "runs.parquet", exc) from None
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


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def group_summary(c: Campaign, ci: int, lv: int, col: dict[str, np.ndarray]) -> dict:
    """The summary of controller ``ci`` at level ``lv`` from its runs' columns
    (:data:`SUMMARY_COLUMNS`): success rate with its 95 % Wilson interval, percentiles of each
    metric, the worst runs with their seeds."""
    ctrl = c.controllers[ci]
    n, k = int(col["run"].size), int(col["success"].sum())
    lo, hi = wilson(k, n)
    entry = {"controller": ctrl, "level_index": lv, "level": _finite(c.levels[lv]), "runs": n,
             "successes": k, "success_rate": k / n if n else None, "wilson95": [lo, hi],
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
                       "rms_error": _finite(col["rms_error"][i]),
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


def read_spec(out: str | Path) -> dict:
    """The campaign spec.json of folder ``out`` as written (a dict with a Campaign's fields),
    or a CampaignError naming the file. :func:`read_campaign` validates its values too."""
    spec_file = Path(out) / "spec.json"
    if not spec_file.is_file():
        raise CampaignError(f"{out}: no campaign here (no spec.json)")
    try:
        spec = json.loads(spec_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CampaignError(f"{spec_file}: not a campaign's spec.json ({exc})") from None
    fields = {f.name for f in dataclasses.fields(Campaign)}
    if not isinstance(spec, dict) or set(spec) != fields:
        missing = sorted(fields - set(spec)) if isinstance(spec, dict) else sorted(fields)
        raise CampaignError(f"{spec_file}: not a campaign's spec.json (fields missing:"
                            f" {', '.join(missing) or 'none'}; written by another version?)")
    return spec


def read_campaign(out: str | Path) -> Campaign:
    """The campaign of folder ``out``: its spec.json validated by the code that validates a
    spec file (:func:`campaign_from_dict`, every error naming spec.json and the field), and
    equal to what that spec gives."""
    spec_file = Path(out) / "spec.json"
    spec = read_spec(out)
    data = {k: spec[k] for k in FIELDS if k in spec and k != "plant"}
    if spec["plant"] is not None:
        data["plant"] = spec["plant"]
    if spec["sweep_field"] is not None:
        levels = spec["levels"]
        data["sweep"] = {"field": spec["sweep_field"], "levels": levels}
        table, _, key = str(spec["sweep_field"]).partition(".")
        if isinstance(data.get(table), dict):  # a level's value is the level's, not the table's
            data[table] = {k: v for k, v in data[table].items() if k != key}
    for table in ("uncertainty", "realism", "gains", "track"):
        if data.get(table) == {}:
            del data[table]
    c = campaign_from_dict(data, str(spec_file))
    now = json.loads(json.dumps(dict(c.to_dict(), model_sha256=spec["model_sha256"])))
    changed = sorted(k for k in now if now[k] != spec[k])
    if changed:
        raise CampaignError(f"{spec_file}: fields {', '.join(changed)} are not what a spec with"
                            " these values gives (edited by hand?)")
    return dataclasses.replace(c, model_sha256=spec["model_sha256"])


def trajectory_row(c: Campaign, run) -> dict:
    """The campaign table's metrics of a replayed run (:class:`ftsm_fast.experiments.Run`),
    computed from its recorded trajectory as the compiled loop accumulates them."""
    tr = run.traj
    e = tr.q[:, run.ref_idx] - tr.q_ref
    k = np.arange(len(tr.t))
    late = 2 * k >= len(k) - 1  # the second half: t_k >= t_end / 2
    rms_joint = np.sqrt(np.mean(e[late] ** 2, axis=0))
    rms = float(np.sqrt(np.mean(rms_joint ** 2)))
    bad = np.nonzero(~(np.abs(e).max(axis=1) < c.reach_tol))[0]
    t_reach = 0.0 if bad.size == 0 else (math.nan if bad[-1] == len(k) - 1
                                         else float((bad[-1] + 1) / c.rate))
    row = {"success": rms < c.success_rms, "rms_error": rms}
    row.update({f"rms_error_q{j + 1}": float(v) for j, v in zip(run.ref_idx, rms_joint,
                                                                strict=True)})
    row.update(max_abs_u=float(np.abs(tr.u).max()), t_reach=_finite(t_reach),
               u_total_variation=float(np.abs(np.diff(tr.u, axis=0)).sum()))
    return row


def replay_settings(out: str | Path, run_id: str) -> tuple[Campaign, str, int, np.ndarray, dict]:
    """(campaign, controller, level, plant parameters (P,), realism options with the run's
    noise seed) of run ``run_id`` = ``CONTROLLER/LEVEL/RUN`` of the campaign in ``out``."""
    c = read_campaign(out)
    model = _model(c.model)
    if manifest_sha256(model) != c.model_sha256:
        raise CampaignError(f"{out}: model {c.model} is not the one the campaign ran (its"
                            " manifest.json changed: rebuilt or another folder)")
    parts = run_id.split("/")
    if len(parts) != 3 or parts[0] not in c.controllers or not all(
            p.isdigit() for p in parts[1:]):
        raise CampaignError(f"run id {run_id!r} must be CONTROLLER/LEVEL/RUN with a controller"
                            f" of {', '.join(c.controllers)}")
    level, run = int(parts[1]), int(parts[2])
    if level >= len(c.levels) or run >= c.runs:
        raise CampaignError(f"run id {run_id!r}: level < {len(c.levels)} and run < {c.runs}")
    params, seeds = draw_plants(c, level, range(run, run + 1))
    _, real = c.at_level(level)
    return c, parts[0], level, params[0], dict(real, seed=int(seeds[0]))

