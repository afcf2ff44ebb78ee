"""Running a campaign: the batches still to run, on a local cluster or a running Dask
scheduler, each written as it finishes; then the results (:func:`ftsm_fast.campaign.results.
finish`). The client warms Numba's cache before it fans out, and each worker process loads it
under a machine-wide file lock (several processes writing one cache at once can crash Numba:
numba issues 4807, 10128)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ftsm_fast.campaign.batch import run_batch, simulate_batch_of, warm_numba
from ftsm_fast.campaign.folder import (
    batch_files,
    batch_name,
    batch_table,
    campaign_sha256,
    count_runs,
    locked,
    pending_batches,
    unwritable,
    write_table,
    write_text,
)
from ftsm_fast.campaign.results import finish
from ftsm_fast.campaign.spec import Campaign, CampaignError, model_of, read_spec

#: Target seconds of compute per task (Dask's own cost per task is 0.2–1 ms).
TASK_SECONDS = 2.0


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


def run_campaign(c: Campaign, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, batch_size: int | None = None,
                 progress: bool = True,
                 on_batch: Callable[[int], None] | None = None, client=None) -> dict:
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
    client : distributed.Client, optional
        A client to run on (a tune's validation campaigns share its cluster); ``workers`` and
        ``scheduler`` then do not apply.
    """
    out = Path(out)
    batches = out / "batches"
    try:
        batches.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise unwritable(batches, exc) from None
    with locked(out):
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
                write_text(spec_file, json.dumps(spec, indent=1) + "\n")
            except OSError as exc:
                raise unwritable(spec_file, exc) from None
        done = batch_files(batches, c)
        written = count_runs(done)
        bar = Progress(c.total_runs, written, None if progress else open(os.devnull, "w"))
        t0 = time.perf_counter()
        timing = {"runs_executed": c.total_runs - written, "warm_workers_s": 0.0}
        if written < c.total_runs:
            _execute(c, spec, batches, done, workers, scheduler, batch_size, bar, on_batch,
                     timing, client)
        bar.close()
        t1 = time.perf_counter()
        summary = finish(c, out)
    # measured here, not part of summary.json: what this call cost
    summary["timing"] = dict(timing, execute_s=t1 - t0, finish_s=time.perf_counter() - t1)
    return summary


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
    warm_numba(Campaign.from_dict(spec))


def worker_spec(c: Campaign, spec: dict) -> dict:
    """The spec the workers get: a model folder as an absolute path (they may run elsewhere)."""
    model = model_of(c.model)
    return spec if model.builtin else dict(spec, model=str(model.folder.resolve()))


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client with at least one worker: a ``LocalCluster`` of ``workers`` single-threaded
    processes (default: one per core), or the running scheduler at ``scheduler``; closed (the
    local cluster too) on exit. A bad address, a scheduler that does not answer, or one without
    workers is a CampaignError naming ``--scheduler``."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
    cluster = None
    if scheduler is None:
        import logging

        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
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
            yield client
    finally:
        if cluster is not None:
            cluster.close()


def warm_workers(client, spec: dict) -> float:
    """Every worker loads the compiled loop once, now (one at a time per machine); seconds."""
    t0 = time.perf_counter()
    client.run(_warm_worker, spec)
    return time.perf_counter() - t0


def slots_of(client) -> int:
    """The tasks the cluster runs at once (its worker threads)."""
    return max(sum(client.nthreads().values()), 1)


def _execute(c, spec, batches, done, workers, scheduler, batch_size, bar, on_batch,
             timing, client=None) -> None:
    from distributed import as_completed

    if scheduler is not None:
        check_scheduler_address(scheduler)
    warm_numba(c)  # the client compiles first: the workers then only read the cache
    t0 = time.perf_counter()
    simulate_batch_of(c, 0, c.controllers[0], range(1))
    per_run = time.perf_counter() - t0
    spec = worker_spec(c, spec)
    with contextlib.nullcontext(client) if client is not None else \
            dask_client(workers, scheduler) as client:
        timing["warm_workers_s"] = warm_workers(client, spec)
        slots = slots_of(client)
        todo = c.total_runs - count_runs(done)
        batch = batch_size or max(1, min(math.ceil(TASK_SECONDS / max(per_run, 1e-6)),
                                         math.ceil(todo / (4 * slots))))
        tasks = pending_batches(c, done, batch)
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
            write_table(batch_table(fut.result(), digest), batches / batch_name(*task))
            fut.release()
            count += 1
            bar.add(task[3] - task[2])
            if on_batch is not None:
                on_batch(count)
            submit()
        timing["worker_max_rss_mib"] = max(client.run(_max_rss_mib).values())
