"""Running a tune: Optuna asks for gains, the campaign engine runs each trial's runs as batches
on Dask, Optuna is told the objectives; the study lives in SQLite (``DIR/study.db``).

Determinism: trials are asked in blocks of a fixed size (the cluster's worker slots when the
study starts, kept in the study), each with a sampler seeded from (seed, trial number). Block
k + 1 is asked, and its runs queued, while block k runs (the sampler sees block k as running:
TPE's constant liar), and a block is told in trial order once its runs are done; so the same
spec, seed and block size give the same trials. The registry's gains are trial 0 when they lie
in the space. A killed tune resumes with
``--resume``: trials asked but not told are evaluated again with the gains already drawn, then
the search goes on as if it had never stopped.
"""

from __future__ import annotations

import collections
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ftsm_fast.campaign.batch import run_batch, warm_numba
from ftsm_fast.campaign.execute import dask_client, slots_of, warm_workers, worker_spec
from ftsm_fast.campaign.folder import locked, unwritable, write_text
from ftsm_fast.tuning.objective import COLUMNS, metrics
from ftsm_fast.tuning.space import TuneError, gains_of, params_of
from ftsm_fast.tuning.spec import Tuning

#: Tasks per worker slot in a block of trials (a trial's runs are split to fill them).
TASKS_PER_SLOT = 2


def storage_url(out: Path) -> str:
    return f"sqlite:///{(out / 'study.db').resolve()}"


def _quiet_optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def trial_seed(t: Tuning, number: int) -> int:
    """The sampler's seed for trial ``number``: from (seed, number) alone, so that a resumed
    study asks what an uninterrupted one would."""
    return int(np.random.SeedSequence([t.seed, number]).generate_state(1)[0])


def sampler_for(t: Tuning, number: int):
    """TPE for one objective, NSGA-II for several, seeded for trial ``number``."""
    optuna = _quiet_optuna()
    seed = trial_seed(t, number)
    if len(t.objectives) == 1:
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=t.startup_trials,
                                          multivariate=True)
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=t.population)


def open_study(t: Tuning, out: Path, resume: bool):
    """The study of ``t`` in ``out/study.db``: created, or with ``resume`` loaded. A folder
    holding another tune, or this one's trials without ``resume``, is refused."""
    optuna = _quiet_optuna()
    spec_file = out / "spec.json"
    spec = t.to_dict()
    if spec_file.exists():
        try:
            before = json.loads(spec_file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TuneError(f"{spec_file}: not a tune's spec.json ({exc})") from None
        ident = {k: v for k, v in spec.items() if k not in ("trials",)}
        old = {k: v for k, v in before.items() if k not in ("trials",)} \
            if isinstance(before, dict) else {}
        changed = sorted(k for k in set(ident) | set(old) if ident.get(k) != old.get(k))
        if changed:
            raise TuneError(f"{out} holds another tune (its spec.json differs in"
                            f" {', '.join(changed)}); give another --out or remove the folder")
    storage = storage_url(out)
    try:
        names = optuna.get_all_study_names(storage) if (out / "study.db").exists() else []
    except Exception as exc:  # SQLAlchemy's or Optuna's (another schema): not a study
        raise TuneError(f"{out / 'study.db'}: not a study Optuna can read"
                        f" ({str(exc).splitlines()[0][:200]}); move it away, or give another"
                        " --out") from None
    others = [n for n in names if n != t.study_name]
    if others:
        raise TuneError(f"{out / 'study.db'} holds another study ({others[0]}); give another"
                        " --out")
    if t.study_name in names and not resume:
        raise TuneError(f"{out} holds this tune's study already; rerun with --resume to go on"
                        " with it, or give another --out")
    write_text(spec_file, json.dumps(spec, indent=1) + "\n")
    return optuna.create_study(storage=storage, study_name=t.study_name,
                               directions=t.directions, load_if_exists=True)


class TrialProgress:
    """One line per finished trial on stderr (a terminal only): the trial's objectives, the
    best so far, seconds per trial and the time left."""

    def __init__(self, t: Tuning, total: int, stream=None):
        self.t, self.total = t, total
        self.stream = sys.stderr if stream is None else stream
        self.on = getattr(self.stream, "isatty", lambda: False)()
        self.t0, self.new = time.perf_counter(), 0

    def add(self, number: int, done: int, m: dict, best: Callable[[], str]) -> None:
        self.new += 1
        if not self.on:  # (the best so far is a query of the study: only for a terminal)
            return
        per = (time.perf_counter() - self.t0) / self.new
        values = ", ".join(f"{o} {m[o]:.4g}" for o in self.t.objectives)
        self.stream.write(f"tune: trial {number} ({done}/{self.total}): {values};"
                          f" best {best()}; {per:.2f} s/trial, ETA {per * (self.total - done):.0f}"
                          " s\n")
        self.stream.flush()


def _objective_values(t: Tuning, m: dict) -> list[float]:
    return [m[o] for o in t.objectives]


def _finite_or_none(m: dict) -> dict:
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
            for k, v in m.items()}


def _best_text(study, t: Tuning) -> str:
    if len(t.objectives) > 1:
        return f"{len(study.best_trials)} on the Pareto front"
    b = study.best_trial
    return f"{b.values[0]:.4g} at trial {b.number}"


def pieces(t: Tuning, slots: int, block: int) -> list[tuple[int, int, int]]:
    """(level, start, stop) of one trial's tasks: its runs split so that a block of trials
    gives about TASKS_PER_SLOT tasks per worker slot."""
    c = t.campaign
    per_level = max(1, math.ceil(TASKS_PER_SLOT * slots / (block * len(c.levels))))
    size = math.ceil(c.runs / min(per_level, c.runs))
    return [(lv, i, min(i + size, c.runs)) for lv in range(len(c.levels))
            for i in range(0, c.runs, size)]


def trial_gains(t: Tuning, trial) -> dict:
    """Every gain of a trial (the registry's trial gets its gains exactly, not through their
    fractions of a bound)."""
    if trial.user_attrs.get("registry_defaults"):
        return dict(t.fixed)
    return gains_of(t.space, trial.params, t.fixed)


def submit(client, t: Tuning, spec: dict, trials: list, tasks: list[tuple[int, int, int]]
           ) -> list:
    """Queue the runs of each trial of ``trials`` (every trial meets the same plants and
    noise: run i's draws come from (seed, i) alone): per trial its gains and its futures."""
    out = []
    for trial in trials:
        gains = trial_gains(t, trial)
        trial_spec = dict(spec, gains={t.controller: gains})
        out.append((gains, [client.submit(run_batch, trial_spec, 0, *task, pure=False)
                            for task in tasks]))
    return out


def gather(client, submitted: list) -> list[tuple[dict, dict, float]]:
    """(gains, metrics over the tuning runs, the workers' seconds in the compiled runs) of each
    submitted trial, in order."""
    out = []
    for gains, futures in submitted:
        parts = client.gather(futures)
        compute = sum(float(p["wall_s"].sum()) for p in parts)
        out.append((gains, metrics({k: np.concatenate([p[k] for p in parts])
                                    for k in COLUMNS}), compute))
    return out


def run_tune(t: Tuning, out: str | Path, *, trials: int | None = None,
             workers: int | None = None, scheduler: str | None = None, resume: bool = False,
             progress: bool = True, on_trial: Callable[[int], None] | None = None) -> dict:
    """Run (or with ``resume`` go on with) tune ``t`` into folder ``out``; returns the summary
    (:func:`ftsm_fast.tuning.report.finish`).

    Parameters
    ----------
    t : Tuning
    out : path
        ``study.db`` (Optuna's SQLite storage, written as every trial is told), ``spec.json``,
        then ``validation/``, ``best.toml``, ``summary.json``, ``summary.md`` and the figures.
    trials : int, optional
        Trials in all (default: the spec's); a resumed study runs only those missing.
    workers, scheduler
        A local cluster of ``workers`` processes (default: one per core), or a running Dask
        scheduler's address.
    resume : bool
        Go on with the study already in ``out``.
    on_trial : callable, optional
        Called with the number of trials told so far by this call (tests stop a tune with it).
    """
    from ftsm_fast.tuning.report import finish

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise unwritable(out / "study.db", exc) from None
    total = trials or t.trials
    with locked(out):
        study = open_study(t, out, resume)
        c = t.campaign
        warm_numba(c)
        spec = worker_spec(c, c.to_dict())
        with dask_client(workers, scheduler) as client:
            warm_workers(client, spec)
            slots = slots_of(client)
            block = int(study.user_attrs.get("block", slots))
            study.set_user_attr("block", block)
            tasks = pieces(t, slots, block)
            start = time.perf_counter()
            bar = TrialProgress(t, total, None if progress else open(os.devnull, "w"))
            told, compute = 0, 0.0
            optuna = _quiet_optuna()
            state = optuna.trial.TrialState
            dist = {d.param: d.distribution() for d in t.space}
            if not study.trials:
                first = params_of(t.space, t.fixed)
                if first is not None:  # the registry's gains are trial 0
                    study.enqueue_trial(first, user_attrs={"registry_defaults": True})
            trials_now = study.get_trials(deepcopy=False)
            done = sum(tr.state == state.COMPLETE for tr in trials_now)
            waiting = [tr.number for tr in trials_now if tr.state == state.WAITING]
            number = [min(waiting) if waiting else len(trials_now)]  # the next trial's
            # a killed run's asked trials (at most two blocks): evaluated again, first
            inflight: collections.deque = collections.deque()
            for tr in trials_now:
                if tr.state == state.RUNNING:
                    # a kill inside an ask leaves a trial without some of its parameters: they
                    # are drawn now by its own seeded sampler, on the state it was asked in
                    study.sampler = sampler_for(t, tr.number)
                    trial = optuna.trial.Trial(study, tr._trial_id)
                    for d in t.space:
                        if d.param not in tr.params:
                            d.suggest(trial)
                    if inflight and inflight[-1][0][0].number // block == tr.number // block:
                        inflight[-1][0].append(trial)
                    else:
                        inflight.append(([trial], None))

            def needed() -> int:
                return total - done - sum(len(b) for b, _ in inflight)

            def ask(count: int) -> list:
                asked = []
                for _ in range(count):
                    study.sampler = sampler_for(t, number[0])
                    asked.append(study.ask(dist))
                    number[0] += 1
                return asked

            if inflight and number[0] % block:  # a block whose asking was cut short
                inflight[-1][0].extend(ask(min(block - number[0] % block, max(needed(), 0))))
            inflight = collections.deque((b, submit(client, t, spec, b, tasks))
                                         for b, _ in inflight)
            # two blocks in flight: block k + 1 is asked (and its runs queued) while block k
            # runs, so the workers never wait for the sampler; it sees block k as running
            while True:
                while len(inflight) < 2 and needed() > 0:
                    b = ask(min(block - number[0] % block, needed()))
                    inflight.append((b, submit(client, t, spec, b, tasks)))
                if not inflight:
                    break
                b, futures = inflight.popleft()
                for tr, (g, m, seconds) in zip(b, gather(client, futures), strict=True):
                    compute += seconds
                    tr.set_user_attr("metrics", _finite_or_none(m))
                    tr.set_user_attr("gains", g)
                    study.tell(tr, _objective_values(t, m))
                    told += 1
                    done += 1
                    bar.add(tr.number, done, m, lambda: _best_text(study, t))
                    if on_trial is not None:
                        on_trial(told)
            # the workers' seconds in the compiled runs, against slots × the trials' wall time
            elapsed = time.perf_counter() - start
            timing = {"trials_told": told, "tune_s": elapsed, "compute_s": compute,
                      "overhead": slots * elapsed / compute - 1.0 if compute else None,
                      "block": block, "slots": slots}
            summary = finish(t, out, study, client)
    summary["timing"] = timing
    return summary
