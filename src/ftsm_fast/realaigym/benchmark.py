"""A controller through the leaderboard's protocol: every case set up
(:func:`case_inputs`), run (:func:`run_cases`, one worker's batch) on a Dask cluster in
resumable batches (:func:`run_benchmark`), then scored as the leaderboard scores
(:mod:`ftsm_fast.realaigym.scores`).

The out folder: ``settings.json`` (what was run: a folder holding other settings is refused),
``cases/batch-*.parquet`` (written as batches finish: an interrupted run resumes where it
stopped), then ``cases.parquet``, ``scores.yml``, ``score.json``, ``scores.png`` and
``report.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ftsm_fast.describe.double_pendulum import DoublePendulum, read_parameters
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.engine import (
    Perturbations,
    PlantSetup,
    python_stepper,
    run_compiled,
    run_python,
    run_tracker,
)

#: Cases per Dask task (a generated law: ~3 ms a case; a Python controller: ~1 s).
BATCH = {"generated": 64, "tracker": 64, "python": 4}


@dataclass(frozen=True)
class Settings:
    """What one benchmark runs (JSON-able: the workers rebuild everything from it)."""

    robot: str
    controller: str             # a registry name or a DFKI entry file
    kind: str                   # "generated", "tracker" or "python"
    gains: dict
    trajectory: str | None
    params: str | None          # the nominal parameter file (None: the leaderboard's)
    criteria: tuple[str, ...]
    seed: int

    def digest(self) -> str:
        """SHA-256 of the settings (each batch file carries it)."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()

    def plant(self) -> DoublePendulum:
        """The nominal plant: the leaderboard's, or ``params`` with the leaderboard's torque
        limits (the controller runs on it; the model criterion varies it)."""
        nominal = None if self.params is None else read_parameters(self.params)
        return P.leaderboard_plant(self.robot, nominal) if self.params is None else \
            nominal.replace(tl=P.leaderboard_plant(self.robot).tl)


def plant_setup(model, plant: DoublePendulum) -> PlantSetup:
    """The engine's plant for ``plant``: the benchmark's gear ratio
    (:data:`~ftsm_fast.realaigym.protocol.PLANT_GEAR_RATIO`), DFKI's actuation matrix (a zero
    torque limit on joint 1 drives joint 2 only, else one on joint 2 joint 1 only, else
    both)."""
    from ftsm_fast.realaigym.controllers import raw_lumped

    tl = plant.tl
    select = (0.0, 1.0) if tl[0] == 0 else (1.0, 0.0) if tl[1] == 0 else (1.0, 1.0)
    return PlantSetup(raw_lumped(model, plant.replace(gr=P.PLANT_GEAR_RATIO)),
                      np.array(plant.b, float), np.array(plant.cf, float),
                      np.array(select, float), np.array(tl, float))


def case_inputs(case: P.Case, nominal: DoublePendulum, times: np.ndarray,
                model) -> tuple[PlantSetup, Perturbations]:
    """The plant and perturbations of ``case``. A case's draws come from
    ``RandomState(case.seed)`` in DFKI's order (the perturbation profile, then 10 normals per
    step), so seeding NumPy's global generator with it makes DFKI's simulator draw the same."""
    steps = times.size - 1
    plant = P.varied(nominal, case.parameter, case.value) if case.criterion == "model" \
        else nominal
    rng = np.random.RandomState(case.seed)
    disturbance = np.zeros((steps, 2))
    if case.criterion == "perturbation":
        profile, _ = P.perturbation_profile(rng)
        disturbance = P.disturbance_per_step(profile, times)
    draws = rng.standard_normal((steps, P.DRAWS_PER_STEP)) if case.criterion in P.RANDOM \
        else np.zeros((steps, P.DRAWS_PER_STEP))
    v = case.value
    meas = (0.0, 0.0, v, v) if case.criterion == "measurement_noise" else (0.0,) * 4
    u_sigma = tuple(v if case.criterion == "u_noise" and plant.tl[i] != 0.0 else 0.0
                    for i in range(2))
    pert = Perturbations(P.delay_steps(v) if case.criterion == "delay" else 0,
                         np.array(meas), np.array(u_sigma),
                         v if case.criterion == "u_responsiveness" else 1.0, draws, disturbance)
    return plant_setup(model, plant), pert


def _runner(settings: Settings):
    """(run one case: (plant, pert, states, torques) → (steps, fault)) for ``settings``."""
    from ftsm_fast.realaigym.controllers import (
        GeneratedLaw,
        TrackerLaw,
        load_entry,
        model_of,
        plant_kernels,
    )

    model = model_of(settings.robot)
    times = P.clock()
    if settings.kind == "generated":
        gen = GeneratedLaw(settings.robot, settings.controller, settings.gains,
                           settings.trajectory)
        law, kernels = gen.law(settings.plant()), gen.kernels()

        def run(plant, pert, states, torques):
            return run_compiled(kernels, plant, pert, law, times, P.DT, states, torques)
    elif settings.kind == "tracker":
        gen = TrackerLaw(settings.robot, settings.controller, settings.gains,
                         settings.trajectory)
        tracked, kernels = gen.law(settings.plant()), gen.kernels()

        def run(plant, pert, states, torques):
            return run_tracker(kernels, plant, pert, tracked, times, P.DT, states, torques)
    else:
        controller = load_entry(settings.controller)
        stepper = python_stepper(plant_kernels(model))

        def run(plant, pert, states, torques):
            controller.reset()
            controller.init()
            return run_python(controller, stepper, plant, pert, times, P.DT, states, torques), 0
    return model, times, run


_RUNNERS: dict[str, tuple] = {}


def run_cases(settings: dict, cases: list[dict], keep_states: bool = False) -> list[dict]:
    """One batch (a worker's task): each case run and checked; rows of the per-case table
    (with ``keep_states``, each row also holds its ``states`` and ``torques``)."""
    s = Settings(**{**settings, "criteria": tuple(settings["criteria"])})
    key = s.digest()
    if key not in _RUNNERS:
        _RUNNERS[key] = _runner(s)
    model, times, run = _RUNNERS[key]
    nominal = s.plant()
    rows = []
    for c in cases:
        case = P.Case(**c)
        plant, pert = case_inputs(case, nominal, times, model)
        states = np.zeros((times.size, 4))
        states[0] = P.X0
        torques = np.zeros((times.size - 1, 2))
        t0 = time.perf_counter()
        steps, fault = run(plant, pert, states, torques)
        wall = time.perf_counter() - t0
        final = states[steps]
        ok = steps == times.size - 1 and P.success(final)
        row = dict(c, case_id=case.case_id, success=bool(ok), steps=int(steps),
                   fault=int(fault), swingup_time=P.swingup_time(times[:steps + 1],
                                                                 states[:steps + 1])
                   if ok else math.nan,
                   q1=final[0], q2=final[1], qd1=final[2], qd2=final[3],
                   max_abs_u=float(np.max(np.abs(torques[:steps]))) if steps else 0.0,
                   wall_s=wall)
        if keep_states:
            row.update(states=states[:steps + 1], torques=torques[:steps])
        rows.append(row)
    return rows


class BenchmarkError(ValueError):
    """A benchmark that cannot run as asked (its message names the option or file)."""


def _batches(cases: list[P.Case], size: int) -> list[tuple[int, int]]:
    return [(i, min(i + size, len(cases))) for i in range(0, len(cases), size)]


def _batch_path(folder: Path, start: int, stop: int) -> Path:
    return folder / f"batch-{start:04d}-{stop:04d}.parquet"


#: Per-case columns of the Parquet tables (``states``/``torques`` stay in memory only).
COLUMNS = ("case_id", "criterion", "parameter", "index", "value", "repetition", "seed",
           "success", "steps", "fault", "swingup_time", "q1", "q2", "qd1", "qd2", "max_abs_u",
           "wall_s")


def _done(folder: Path, digest: str, spans: list[tuple[int, int]]) -> set[tuple[int, int]]:
    """The batches already written for these settings; a batch file of other settings is
    refused (the folder's settings.json said these)."""
    import pyarrow.parquet as pq

    from ftsm_fast.campaign.folder import BATCH_KEY

    done = set()
    for start, stop in spans:
        path = _batch_path(folder, start, stop)
        path.with_name(path.name + ".tmp").unlink(missing_ok=True)
        if path.is_file():
            if (pq.read_schema(path).metadata or {}).get(BATCH_KEY) != digest.encode():
                raise BenchmarkError(f"{path}: written for other settings; remove the folder"
                                     " or give another --out")
            done.add((start, stop))
    return done


def run_benchmark(settings: Settings, out: str | Path, *, workers: int | None = None,
                  scheduler: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) the benchmark of ``settings`` into ``out`` and score it; returns the
    score (``score.json``'s content). ``workers`` = 0 runs in this process (no Dask);
    otherwise a local cluster of ``workers`` processes (default: one per core) or the Dask
    scheduler at ``scheduler``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ftsm_fast.campaign.execute import Progress, dask_client
    from ftsm_fast.campaign.folder import batch_table, locked, write_table, write_text
    from ftsm_fast.realaigym.scores import write_results

    out = Path(out)
    folder = out / "cases"
    folder.mkdir(parents=True, exist_ok=True)
    spec = asdict(settings)
    digest = settings.digest()
    with locked(out):
        spec_file = out / "settings.json"
        if spec_file.exists() and json.loads(spec_file.read_text()) != json.loads(
                json.dumps(spec)):
            raise BenchmarkError(f"{out} holds another benchmark (its settings.json differs);"
                                 " give another --out or remove the folder")
        write_text(spec_file, json.dumps(spec, indent=1) + "\n")
        cases = P.cases(settings.plant(), settings.criteria, settings.seed)
        spans = _batches(cases, BATCH[settings.kind])
        done = _done(folder, digest, spans)
        todo = [s for s in spans if s not in done]
        bar = Progress(len(cases), sum(b - a for a, b in done),
                       None if progress else open(os.devnull, "w"))
        t0 = time.perf_counter()

        def write(span, rows):
            cols = {c: [r[c] for r in rows] for c in COLUMNS}
            write_table(batch_table(cols, digest), _batch_path(folder, *span))
            bar.add(span[1] - span[0])

        payload = {s: [asdict(c) for c in cases[s[0]:s[1]]] for s in todo}
        if todo and workers == 0:
            for span in todo:
                write(span, run_cases(spec, payload[span]))
        elif todo:
            from distributed import as_completed

            run_cases(spec, payload[todo[0]][:1])  # compile (or load Numba's cache) first
            with dask_client(workers, scheduler) as client:
                futures = {client.submit(run_cases, spec, payload[s], pure=False): s
                           for s in todo}
                for fut in as_completed(futures):
                    write(futures[fut], fut.result())
                    fut.release()
        bar.close()
        elapsed = time.perf_counter() - t0
        table = pa.concat_tables([pq.read_table(_batch_path(folder, *s)) for s in spans])
        write_table(table.replace_schema_metadata(None), out / "cases.parquet")
        return write_results(settings, table.to_pandas(), out,
                             {"run_s": elapsed, "cases_run": sum(b - a for a, b in todo)})
