"""One batch of a campaign, on a Dask worker: runs start…stop−1 of one controller at one sweep
level, inside one compiled call; its rows as columns."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from ftsm_fast.campaign.spec import Campaign, model_of, plant_table
from ftsm_fast.sim.closed_loop import DIVERGED, DONE
from ftsm_fast.sim.realism import draw_parameters, run_seeds


def draw_plants(c: Campaign, level: int, runs: range) -> tuple[np.ndarray, np.ndarray]:
    """(plant parameters (R, P), noise seeds (R,)) of the runs ``runs`` of level ``level``
    (kept per process: a tune's trials all meet the same plants)."""
    key = (c.model, c.model_sha256, c.seed, json.dumps(c.at_level(level)[0], sort_keys=True),
           runs.start, runs.stop)
    if key not in _PLANTS:
        if len(_PLANTS) >= MAX_KEPT:
            _PLANTS.clear()
        _PLANTS[key] = _draw_plants(c, level, runs)
    params, seeds = _PLANTS[key]
    return params.copy(), seeds.copy()


#: Plant draws kept per process (a batch's are a few kB).
MAX_KEPT = 256
_PLANTS: dict = {}


def _draw_plants(c: Campaign, level: int, runs: range) -> tuple[np.ndarray, np.ndarray]:
    model = model_of(c.model)
    unc, _ = c.at_level(level)
    table, dist, payload = plant_table(model, unc, "[uncertainty]")
    params, seeds = [], []
    for i in runs:
        rng, noise_seed = run_seeds(c.seed, i)
        params.append(draw_parameters(model, table, dist, rng, payload))
        seeds.append(noise_seed)
    return np.array(params).reshape(len(runs), len(model.param_names)), \
        np.array(seeds, np.int64)


_WARM: list[bool] = []


def warm_numba(c: Campaign) -> None:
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
        # one whole run: its types are the task's
        simulate_batch_of(c, 0, c.controllers[0], range(1))
    _WARM.append(True)


def simulate_batch_of(c: Campaign, level: int, controller: str, runs: range):
    from ftsm_fast.sim.experiments import simulate_batch

    params, seeds = draw_plants(c, level, runs)
    _, real = c.at_level(level)
    result = simulate_batch(
        c.scenario, plant_params=params, model=model_of(c.model), controller=controller,
        plant=c.plant, rate=c.rate, substeps=c.substeps,
        duration=c.duration, threads=1,
        track_options=c.track or None, realism=real, seeds=seeds,
        gains=c.gains.get(controller), settle_tol=c.settle_tol,
        joint_friction=c.joint_friction)
    return params, seeds, result


def run_batch(spec: dict, ci: int, level: int, start: int, stop: int) -> dict:
    """Runs start…stop−1 of controller ``ci`` at sweep level ``level``: one row per run (the
    columns of docs/campaigns.md), as a dict of NumPy arrays. Runs on a Dask worker."""
    c = Campaign.from_dict(spec)
    warm_numba(c)
    model = model_of(c.model)
    controller = c.controllers[ci]
    t0 = time.perf_counter()
    params, seeds, res = simulate_batch_of(c, level, controller, range(start, stop))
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
    for j, joint in enumerate(model.controllers[controller].tracked):
        cols[f"rms_error_q{joint + 1}"] = res.rms_error[:, j]
    cols["max_abs_u"] = res.max_abs_u.max(axis=1)
    cols["t_settle"] = res.t_settle
    cols["u_total_variation"] = res.u_total_variation.sum(axis=1)
    cols["wall_s"] = np.full(count, wall)
    for p, name in enumerate(model.param_names):
        cols[f"param_{name}"] = params[:, p]
    return cols


def batch_columns(c: Campaign) -> list[str]:
    """The columns of a batch file and of runs.parquet, in order (docs/campaigns.md)."""
    model = model_of(c.model)
    # every controller of a campaign runs its scenario: they track the same joints
    ref = model.controllers[c.controllers[0]].tracked
    return ["controller", "level_index", "level", "run", "noise_seed", "success", "diverged",
            "fault", "reason", "samples", "rms_error",
            *(f"rms_error_q{j + 1}" for j in ref), "max_abs_u", "t_settle",
            "u_total_variation", "wall_s", *(f"param_{p}" for p in model.param_names)]
