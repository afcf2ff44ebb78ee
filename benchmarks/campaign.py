"""The campaign section: runs per second of ``ftsm_fast.campaign`` on 1 worker and on every
core, against the plain compiled loop (``simulate_batch`` on one thread) on the same plants in
the same process, the scaling from 1 to all workers, and the peak memory of writing a
campaign's table, summary and figures for a small and a 10× larger campaign
(``python -m benchmarks.campaign --finish-memory 20000 200000`` alone)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: The fixed spec: law 44 on A1 of the paper's arm, masses within ±20 %, 5 s at 1 kHz.
SPEC = dict(scenario="A1", controllers=["step"], seed=0, duration=5.0, rate=1000.0,
            success_rms=0.01, uncertainty={"masses": 0.2})


def campaign_section(runs: int, progress=print, cores: int | None = None,
                     memory_runs: tuple[int, int] = (20_000, 200_000),
                     one_worker: bool = True) -> dict:
    """Time a ``runs``-run campaign on local clusters of 1 and of ``cores`` workers (default:
    one per core; started before the clock, as a long-lived cluster would be) and the plain
    loop on the same plants; then :func:`finish_memory` of ``memory_runs``."""
    from distributed import Client, LocalCluster

    from ftsm_fast.campaign import campaign_from_dict, run_campaign
    from ftsm_fast.campaign.batch import simulate_batch_of

    c = campaign_from_dict(dict(SPEC, runs=runs), "benchmarks/campaign.py")
    simulate_batch_of(c, 0, "step", range(2))  # compile
    t0 = time.perf_counter()
    simulate_batch_of(c, 0, "step", range(runs))
    plain = (time.perf_counter() - t0) / runs
    cores = cores or os.cpu_count() or 1
    out = {"spec": dict(SPEC, runs=runs), "cores": cores, "plain_loop_s_per_run": plain}
    for workers in sorted({1, cores} if one_worker else {cores}):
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
    one, all_ = out.get("workers_1"), out[f"workers_{cores}"]
    out["runs_per_s_all"] = all_["runs_per_s"]
    # per-run cost of the campaign on one worker over the plain loop's: Dask, batching, Parquet
    out["runs_per_s_1"] = one and one["runs_per_s"]
    out["overhead_1"] = one and 1.0 / (one["runs_per_s"] * plain) - 1.0
    out["scaling_efficiency"] = one and all_["runs_per_s"] / (cores * one["runs_per_s"])
    progress(f"campaign: peak memory of finishing {memory_runs[0]} and {memory_runs[1]} runs")
    out["finish_memory"] = finish_memory(*memory_runs)
    return out


#: The finish step in a fresh process, its peak resident memory (KiB on Linux) printed last.
FINISH = """import json, resource, sys
from pathlib import Path
from ftsm_fast.campaign import Campaign, finish
c = Campaign.from_dict(json.loads(Path(sys.argv[1]).read_text()))
finish(c, Path(sys.argv[2]))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def finish_memory(small: int, large: int, batch: int = 1000) -> dict:
    """Peak resident memory of a fresh process that writes runs.parquet, summary.json and the
    figures of campaigns of ``small`` and ``large`` runs (one controller, one level) from
    batch files of ``batch`` runs as the campaign writes them: its columns, their types, each
    run's own noise seed and the campaign's hash, random metrics. Streaming keeps the ratio
    near 1; a table held whole grows with the runs."""
    from ftsm_fast.campaign import campaign_from_dict, campaign_sha256, run_batch
    from ftsm_fast.campaign.folder import batch_name, batch_table, write_table

    out = {"batch_runs": batch}
    template = None
    for runs in (small, large):
        c = campaign_from_dict(dict(SPEC, runs=runs), "benchmarks/campaign.py")
        template = template or run_batch(c.to_dict(), 0, 0, 0, 1)  # its columns and types
        rng = np.random.default_rng(runs)
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            (folder / "batches").mkdir()
            for start in range(0, runs, batch):
                write_table(batch_table(_synthetic_rows(c, template, start,
                                                          min(start + batch, runs), rng),
                                          campaign_sha256(c)),
                             folder / "batches" / batch_name(0, 0, start,
                                                              min(start + batch, runs)))
            (folder / "spec.json").write_text(json.dumps(c.to_dict()))
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", FINISH, str(folder / "spec.json"),
                                   str(folder)], capture_output=True, text=True, check=True)
            out[f"runs_{runs}"] = {"peak_rss_mib": int(proc.stdout.split()[-1]) / 1024,
                                   "wall_s": time.perf_counter() - t0}
    out["large_over_small"] = (out[f"runs_{large}"]["peak_rss_mib"]
                               / out[f"runs_{small}"]["peak_rss_mib"])
    out["runs"] = [small, large]
    return out


def _synthetic_rows(c, template: dict, start: int, stop: int, rng) -> dict:
    """Rows start…stop−1 with the template's columns and dtypes (see :func:`finish_memory`)."""
    from ftsm_fast.sim.realism import noise_seed

    n = stop - start
    cols = {k: np.resize(v, n) for k, v in template.items()}
    cols["run"] = np.arange(start, stop, dtype=cols["run"].dtype)
    cols["noise_seed"] = np.array([noise_seed(c.seed, r) for r in range(start, stop)],
                                  dtype=cols["noise_seed"].dtype)
    for k in ("rms_error", "max_abs_u", "t_settle", "u_total_variation", "wall_s"):
        cols[k] = rng.lognormal(size=n)
    cols["success"] = cols["rms_error"] < 1.0
    return cols


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmarks.campaign",
                                     description="the peak memory of a campaign's finish step")
    parser.add_argument("--finish-memory", nargs=2, type=int, metavar=("SMALL", "LARGE"),
                        required=True, help="runs of the two campaigns")
    args = parser.parse_args()
    print(json.dumps(finish_memory(*args.finish_memory), indent=1))
