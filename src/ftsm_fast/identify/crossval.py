"""Cross-validation of the identification's choices: leave one log out (or one group of logs:
a design, a day; the spec's ``[cv] groups``), fit the rest, and score the model that fit would
write on the samples left out — for every combination of the choices in the spec's ``[cv]``
grid (:data:`ftsm_fast.identify.spec.CV_GRID`: filter cut-off, how the Coulomb columns meet
the filter, estimator, torque offsets).

Every choice is scored on the same held-out samples, prepared one way whatever the choice: the
spec's own ``[filter]``, and the model evaluated as a plant evaluates it (friction of the
filtered q̇, no torque offset: the written model has none). The score of a choice is the mean
over joints of its mean held-out RMSE divided by that joint's torque standard deviation; the
lowest wins (a tie within :data:`TIE`, the first in grid order). The choices are scored in
forked worker processes, one per core (:func:`workers`), each with one BLAS thread. With a DFKI
parameter file (``--compare dfki``), each fold also refits the lab's identification on the same
training logs (:func:`ftsm_fast.identify.dfki.refit`) and scores it, and the file's own
parameters, on the same samples; and the winner, the refit and the file run free simulations
(:mod:`ftsm_fast.identify.freesim`) on every held-out log.
"""

from __future__ import annotations

import dataclasses
import itertools
import sys
import time

import numpy as np

from ftsm_fast.core.parameters import COULOMB_VELOCITY, coulomb_shape
from ftsm_fast.identify import fit as fits
from ftsm_fast.identify import freesim
from ftsm_fast.identify.logs import Samples, load_samples
from ftsm_fast.identify.report import standard_estimate
from ftsm_fast.identify.spec import CV_GRID, IdentifySpec

#: Every how many samples the free-simulation trace keeps (the figure's data).
TRACE_EVERY = 5
#: Scores within this relative difference of the lowest tie (rounding, which may differ with the
#: machine and the BLAS threads).
TIE = 1e-9
#: The choices' order in tables.
CHOICE_FIELDS = tuple(CV_GRID)


def choices(spec: IdentifySpec) -> list[dict]:
    """Every combination of the spec's ``[cv]`` grid, but the rotor coupling only with the
    physical fit: κ adds no base parameter (:mod:`ftsm_fast.describe.chain`), so an OLS, WLS
    or IV fit with it is the fit without it."""
    grid = spec.cv or CV_GRID
    every = (dict(zip(CHOICE_FIELDS, values, strict=True))
             for values in itertools.product(*(grid[k] for k in CHOICE_FIELDS)))
    return [c for c in every if not (c["rotor_coupling"] and c["fit"] != "physical")]


def own_choice(spec: IdentifySpec) -> dict:
    """The spec's own values of the choices."""
    return {"cutoff_hz": spec.filter["cutoff_hz"], "friction_filter": spec.friction_filter,
            "coulomb_law": spec.coulomb_law, "fit": spec.fit, "offset": spec.offset,
            "rotor_coupling": bool(spec.rotor_coupling) and spec.couple}


def with_choice(spec: IdentifySpec, choice: dict) -> IdentifySpec:
    """``spec`` with ``choice``'s values."""
    return dataclasses.replace(spec, filter={**spec.filter, "cutoff_hz": choice["cutoff_hz"]},
                               friction_filter=choice["friction_filter"], fit=choice["fit"],
                               offset=choice["offset"], couple=choice["rotor_coupling"],
                               coulomb_law=choice["coulomb_law"])


def folds(spec: IdentifySpec) -> list[list[int]]:
    """The logs (indices into ``spec.data``) each fold leaves out."""
    groups = spec.groups or [str(k) for k in range(len(spec.data))]
    return [[k for k, g in enumerate(groups) if g == name] for name in dict.fromkeys(groups)]


def model_torque(problem: fits.Problem, structure, pi: np.ndarray, law: str):
    """The torque model (q, q̇, q̈ → τ, (N, m) each) of standard values ``pi`` as the written
    model has it: no torque offset, friction of q̇ by the Coulomb ``law``."""
    pi = pi.copy()
    pi[[k for k, n in enumerate(problem.names) if n.startswith("offset")]] = 0.0

    def torque(q, qd, qdd):
        states = fits.States(q, qd, qdd, coulomb_shape(law, qd, COULOMB_VELOCITY))
        return problem.torque(structure, states, pi)
    return torque


def _rmse(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((predicted - measured) ** 2, axis=0))


def _summary(rmse: np.ndarray, scale: np.ndarray) -> dict:
    """Per joint over the folds (rows of ``rmse``): mean, min, max; and the score."""
    return {"rmse": rmse.tolist(), "mean": rmse.mean(axis=0).tolist(),
            "min": rmse.min(axis=0).tolist(), "max": rmse.max(axis=0).tolist(),
            "score": float(np.mean(rmse.mean(axis=0) / scale))}


@dataclasses.dataclass
class _Job:
    """What every fold of every choice reads (a forked worker's copy): the spec, the
    structures, the limits, the evaluation samples, the folds, and a cache of each
    preparation's samples and stacked problem."""

    spec: IdentifySpec
    structures: dict
    effort: np.ndarray
    velocity: np.ndarray
    held: Samples
    groups: list[list[int]]
    cache: dict = dataclasses.field(default_factory=dict)

    def folds(self, choice: dict):
        """Per fold of ``choice``: its problem, its standard values and its held-out RMSE
        (m,), and the choice's structure."""
        variant = with_choice(self.spec, choice)
        key = tuple(choice[k] for k in CHOICE_FIELDS if k != "fit")
        structure = self.structures[choice["rotor_coupling"]]
        if key not in self.cache:
            samples = load_samples(self.spec.data, variant, structure.m, self.effort,
                                   self.velocity)
            self.cache[key] = (samples, fits.Problem.of(structure, variant, samples))
        samples, problem = self.cache[key]
        out = []
        for left in self.groups:
            train = ~np.isin(samples.run, left)
            sub = problem.select(train)
            pi = standard_estimate(sub, fits.estimate(sub, variant, structure,
                                                      samples.select(train)))
            ev = self.held.select(np.isin(self.held.run, left))
            torque = model_torque(sub, structure, pi, choice["coulomb_law"])
            out.append((sub, pi, _rmse(ev.tau, torque(ev.q, ev.qd, ev.qdd))))
        return structure, out


#: The job a forked worker reads (set before the pool forks).
_JOB: _Job | None = None


def _score(item: tuple[int, dict]) -> tuple[int, np.ndarray]:
    """A worker's task: the held-out RMSE (folds, m) of choice ``item``."""
    from threadpoolctl import threadpool_limits

    c, choice = item
    with threadpool_limits(1):  # the processes share the cores: no BLAS threads on top
        return c, np.array([r for _, _, r in _JOB.folds(choice)[1]])


def workers() -> int:
    """Processes for the cross-validation: the cores this process may use, at most 8."""
    import os

    return max(1, min(8, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                      else os.cpu_count() or 1))


def _scores(job: _Job, grid: list[dict], processes: int):
    """(choice index, RMSE (folds, m)) of every choice, in order: forked worker processes
    (each with its own cache) when ``processes`` > 1 and the platform forks, else here."""
    import multiprocessing

    global _JOB
    if processes > 1 and len(grid) > 1 and "fork" in multiprocessing.get_all_start_methods():
        from concurrent.futures import ProcessPoolExecutor

        _JOB = job
        try:
            with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("fork")
                                     ) as pool:
                # contiguous chunks: neighbouring choices share a preparation (the cache)
                yield from pool.map(_score, enumerate(grid),
                                    chunksize=max(1, len(grid) // (4 * processes)))
        finally:
            _JOB = None
        return
    for c, choice in enumerate(grid):
        yield c, np.array([r for _, _, r in job.folds(choice)[1]])


def cross_validate(spec: IdentifySpec, structures: dict, effort: np.ndarray,
                   velocity: np.ndarray, grid: list[dict] | None = None, reference=None,
                   log=None, processes: int | None = None) -> dict:
    """The cross-validation table of ``grid`` (default :func:`choices`) on ``spec.data``, the
    structure of each choice ``structures[choice["rotor_coupling"]]``, with
    the DFKI peers when ``reference`` (a
    :class:`~ftsm_fast.describe.double_pendulum.DoublePendulum`) is given; ``log(line)`` is
    told of every finished choice (progress); ``processes`` (default :func:`workers`) score the
    choices side by side (the same numbers as one). Returns ``choices`` (each ``choice`` and
    its :func:`_summary`), ``best`` (index), ``folds`` (the logs each leaves out), ``peers``,
    ``free_simulation`` and ``seconds``."""
    start = time.perf_counter()
    grid = grid or choices(spec)
    m = next(iter(structures.values())).m
    plain = dataclasses.replace(spec, friction_filter="plain")
    held = load_samples(spec.data, plain, m, effort, velocity)  # the one evaluation
    scale = np.maximum(held.tau.std(axis=0), 1e-12)
    groups = folds(spec)
    names = [[spec.data[k].name for k in g] for g in groups]
    job = _Job(spec, structures, effort, velocity, held, groups)
    rows: list[dict] = [{} for _ in grid]
    for done, (c, rmse) in enumerate(_scores(job, grid, processes or workers()), start=1):
        rows[c] = {"choice": grid[c], **_summary(rmse, scale)}
        if log is not None:
            log(f"cv {done}/{len(grid)}: " + ", ".join(f"{k} {v}" for k, v in grid[c].items())
                + f": score {rows[c]['score']:.4f}")
    scores = np.array([r["score"] for r in rows])
    # a tie (within rounding: the coupling's twin fits) goes to the first, the simpler choice
    best = int(np.flatnonzero(scores <= scores.min() * (1 + TIE))[0])
    out = {"choices": rows, "best": best, "folds": names, "score_scale": scale.tolist(),
           "evaluation": {"filter": dict(spec.filter), "friction": "of the filtered q̇",
                          "samples": len(held)}}
    structure, models = job.folds(grid[best])  # the winner's fold models, again here
    law = grid[best]["coulomb_law"]
    runs = {"ours": [model_torque(sub, structure, pi, law) for sub, pi, _ in models]}
    if reference is not None:
        from ftsm_fast.identify import dfki

        matrices = dfki.refit_matrices(spec.data, reference)
        refits = [dfki.refit([matrices[k] for k in range(len(spec.data)) if k not in g],
                             reference) for g in groups]
        peers = {"dfki_refit": refits, "dfki_file": [reference] * len(groups)}
        out["peers"] = {}
        for name, sets in peers.items():
            rmse = []
            for g, p in zip(groups, sets, strict=True):
                ev = held.select(np.isin(held.run, g))
                rmse.append(_rmse(ev.tau, dfki.plant_torque(p, ev.q, ev.qd, ev.qdd)))
            out["peers"][name] = _summary(np.array(rmse), scale)
            runs[name] = [_plant(p) for p in sets]
        out["dfki_refit_parameters"] = [dataclasses.asdict(p) for p in refits]
    out["free_simulation"] = free_simulation(held, groups, runs)
    first = held.select(np.isin(held.run, groups[0]))
    out["free_simulation_trace"] = {  # the first fold's first 2 s window: the figure's data
        "log": names[0][0], **{name: trace(first, models[0], freesim.WINDOWS_S[-1])
                               for name, models in runs.items()}}
    out["seconds"] = time.perf_counter() - start
    return out


def _plant(p):
    from ftsm_fast.identify import dfki

    def torque(q, qd, qdd):
        return dfki.plant_torque(p, q, qd, qdd)
    return torque


def free_simulation(held: Samples, groups: list[list[int]], runs: dict) -> dict:
    """Per window length (:data:`ftsm_fast.identify.freesim.WINDOWS_S`) and model of ``runs``
    (name → one torque model per fold): the angle RMSE per joint over every held-out log's
    windows (:func:`ftsm_fast.identify.freesim.angle_rmse` pooled over the logs)."""
    out = {}
    for length in freesim.WINDOWS_S:
        row = {}
        for name, models in runs.items():
            sq, count, windows, diverged = 0.0, 0, 0, 0
            for g, torque in zip(groups, models, strict=True):
                s = held.select(np.isin(held.run, g))
                free = freesim.simulate(torque, s.t, s.q, s.qd, s.tau, length)
                ok = ~free.diverged
                err = free.q[ok] - s.q[free.index[ok]]
                sq = sq + np.sum(err ** 2, axis=(0, 1))
                count += err.shape[0] * err.shape[1]
                windows += len(ok)
                diverged += int((~ok).sum())
            row[name] = {"rmse": (np.sqrt(sq / max(count, 1))).tolist(), "windows": windows,
                         "diverged": diverged}
        out[f"{length:g}"] = row
    return out


def trace(s: Samples, torque, length: float) -> dict:
    """The first free-simulation window of ``length`` s of samples ``s``: time, measured and
    simulated angles (lists: the figure's data)."""
    free = freesim.simulate(torque, s.t, s.q, s.qd, s.tau, length)
    every = slice(None, None, TRACE_EVERY)
    return {"t": s.t[free.index[0]][every].tolist(),
            "measured": s.q[free.index[0]][every].tolist(),
            "simulated": free.q[0][every].tolist()}


def markdown(cv: dict, joints: list[str]) -> str:
    """``cv.md``: the choices sorted by score, the peers, the free simulation."""
    head = ["rank", *CHOICE_FIELDS, *(f"{j}: mean [min, max] (N m)" for j in joints), "score"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = sorted(range(len(cv["choices"])), key=lambda k: cv["choices"][k]["score"])

    def cells(r):
        return [f"{r['mean'][j]:.4f} [{r['min'][j]:.4f}, {r['max'][j]:.4f}]"
                for j in range(len(joints))]
    for rank, k in enumerate(order, start=1):
        r = cv["choices"][k]
        lines.append("| " + " | ".join([str(rank), *(str(r["choice"][f]) for f in
                                                      CHOICE_FIELDS), *cells(r),
                                        f"{r['score']:.4f}"]) + " |")
    names = {"dfki_refit": "DFKI's identification refit on the same training logs",
             "dfki_file": "DFKI's parameter file as given"}
    for name, r in cv.get("peers", {}).items():
        lines.append("| — | " + names[name] + " |" + " |" * (len(CHOICE_FIELDS) - 1) + " "
                     + " | ".join(cells(r)) + f" | {r['score']:.4f} |")
    folds = "; ".join(", ".join(f) for f in cv["folds"])
    parts = [f"Leave-one-out cross-validation over {len(cv['folds'])} folds (each leaves out:"
             f" {folds}); held-out torque RMSE per joint over the folds. Score: the mean over"
             " joints of the mean RMSE ÷ the joint's torque standard deviation"
             f" ({', '.join(f'{x:.4f}' for x in cv['score_scale'])} N m). Evaluation: the spec's"
             f" filter (cut-off {cv['evaluation']['filter']['cutoff_hz']:g} Hz), friction of the"
             " filtered q̇, no torque offset.", "", *lines, ""]
    fs = cv["free_simulation"]
    rows = ["| window (s) | model | " + " | ".join(f"{j} angle RMSE (rad)" for j in joints)
            + " | windows | diverged |", "|" + "---|" * (len(joints) + 4)]
    labels = {"ours": "ours (the best choice)", **names}
    for length, models in fs.items():
        for name, r in models.items():
            rows.append(f"| {length} | {labels[name]} | "
                        + " | ".join(f"{x:.4f}" for x in r["rmse"])
                        + f" | {r['windows']} | {r['diverged']} |")
    parts += ["Free simulation on the held-out logs (from the logged state, driven by the"
              " logged torque, nothing fed back; each fold's model on the logs it left out):",
              "", *rows, ""]
    return "\n".join(parts)


def progress(line: str) -> None:
    """Progress on stderr."""
    print(line, file=sys.stderr, flush=True)
