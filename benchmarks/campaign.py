"""The campaign section: runs per second of ``ftsm_fast.campaign`` on 1 worker and on every
core, against the plain compiled loop (``simulate_batch`` on one thread) on the same plants in
the same process, and the scaling from 1 to all workers."""

from __future__ import annotations

import logging
import os
import tempfile
import time
from pathlib import Path

#: The fixed spec: law 44 on A1 of the paper's arm, masses within ±20 %, 5 s at 1 kHz.
SPEC = dict(scenario="A1", controllers=["step"], seed=0, duration=5.0, rate=1000.0,
            success_rms=0.01, uncertainty={"masses": 0.2})


def campaign_section(runs: int, progress=print, cores: int | None = None) -> dict:
    """Time a ``runs``-run campaign on local clusters of 1 and of ``cores`` workers (default:
    one per core; started before the clock, as a long-lived cluster would be) and the plain
    loop on the same plants."""
    from distributed import Client, LocalCluster

    from ftsm_fast.campaign import _simulate, campaign_from_dict, run_campaign

    c = campaign_from_dict(dict(SPEC, runs=runs), "benchmarks/campaign.py")
    _simulate(c, 0, "step", range(2))  # compile
    t0 = time.perf_counter()
    _simulate(c, 0, "step", range(runs))
    plain = (time.perf_counter() - t0) / runs
    cores = cores or os.cpu_count() or 1
    out = {"spec": dict(SPEC, runs=runs), "cores": cores, "plain_loop_s_per_run": plain}
    for workers in sorted({1, cores}):
        progress(f"campaign: {runs} runs on {workers} worker(s)")
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
                Client(cluster), tempfile.TemporaryDirectory() as tmp:
            summary = run_campaign(c, Path(tmp) / "out", scheduler=cluster.scheduler_address,
                                   progress=False)
        t = summary["timing"]
        # the steady state of a long-lived cluster: without the workers' one-time load of
        # the compiled loop (reported beside it)
        steady = t["execute_s"] - t["warm_workers_s"]
        out[f"workers_{workers}"] = {"execute_s": t["execute_s"],
                                     "warm_workers_s": t["warm_workers_s"],
                                     "finish_s": t["finish_s"], "runs_per_s": runs / steady}
    one, all_ = out["workers_1"], out[f"workers_{cores}"]
    out["runs_per_s_1"] = one["runs_per_s"]
    out["runs_per_s_all"] = all_["runs_per_s"]
    # per-run cost of the campaign on one worker over the plain loop's: Dask, batching, Parquet
    out["overhead_1"] = 1.0 / (one["runs_per_s"] * plain) - 1.0
    out["scaling_efficiency"] = all_["runs_per_s"] / (cores * one["runs_per_s"])
    return out
