"""A campaign's folder on disk: batch files named by their runs and carrying their campaign's
hash, checked before they are trusted; atomic writes; the folder's lock."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from pathlib import Path

from ftsm_fast.campaign.spec import Campaign, CampaignError

#: A batch file's name: controller index, level index, runs start…stop−1 (client-written only).
BATCH_NAME = re.compile(r"c(\d{3})-l(\d{3})-r(\d{9})-(\d{9})\.parquet")
#: The key, in a batch file's Parquet metadata, of the hash of the campaign it was computed for.
BATCH_KEY = b"ftsm_fast.campaign_sha256"


def batch_name(ci: int, level: int, start: int, stop: int) -> str:
    return f"c{ci:03d}-l{level:03d}-r{start:09d}-{stop:09d}.parquet"


def campaign_sha256(c: Campaign) -> str:
    """The hash of a campaign's spec (its model's manifest hash included): every batch file
    carries the hash of the campaign that computed it."""
    text = json.dumps(c.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def stale_batch(path: Path, why: str) -> CampaignError:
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
            raise stale_batch(f, "not a batch file (expected a file named"
                                  " cNNN-lNNN-rNNNNNNNNN-NNNNNNNNN.parquet, written by the"
                                  " campaign itself)")
        ci, lv, start, stop = (int(x) for x in match.groups())
        if ci >= len(c.controllers) or lv >= len(c.levels) or not start < stop <= c.runs:
            raise stale_batch(f, f"names runs outside this campaign ({len(c.controllers)}"
                                  f" controllers, {len(c.levels)} levels, {c.runs} runs)")
        try:
            meta = pq.read_schema(f).metadata or {}
        except (OSError, pa.ArrowException) as exc:
            raise stale_batch(f, f"not a readable Parquet file ({str(exc)[:120]})") from None
        if meta.get(BATCH_KEY) != digest:
            raise stale_batch(f, "was computed for another campaign (its metadata holds"
                                  " another spec's hash, or none)")
        done.setdefault((ci, lv), []).append((start, stop, f))
    for ranges in done.values():
        ranges.sort()
        for (_, stop, f), (start, _, g) in zip(ranges, ranges[1:], strict=False):
            if start < stop:
                raise stale_batch(g, f"its runs overlap those of {f.name}")
    return done


def count_runs(done: dict) -> int:
    return sum(stop - start for ranges in done.values() for start, stop, _ in ranges)


def pending_batches(c: Campaign, done: dict, batch: int):
    """(controller, level, start, stop) of every batch still to run, lazily: the gaps between
    the written ranges of each (controller, level), in pieces of at most ``batch`` runs."""
    for ci in range(len(c.controllers)):
        for lv in range(len(c.levels)):
            edge = 0
            for start, stop, _ in [*done.get((ci, lv), []), (c.runs, c.runs, None)]:
                for i in range(edge, start, batch):
                    yield ci, lv, i, min(i + batch, start)
                edge = max(edge, stop)


def unwritable(path: Path, exc: OSError) -> CampaignError:
    return CampaignError(f"{path.parent}: cannot write {path.name} ({exc.strerror or exc});"
                         " every batch finished before is kept: make room and rerun the same"
                         " command to resume")


def write_table(table, path: Path) -> None:
    """Write a table atomically (a crash leaves no half-written file under the final name); a
    full disk or another write error is a CampaignError naming the folder."""
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise unwritable(path, exc) from None


def batch_table(cols: dict, digest: str):
    """A batch's rows as a table carrying the hash of its campaign."""
    import pyarrow as pa

    return pa.table(cols).replace_schema_metadata({BATCH_KEY: digest.encode()})


@contextlib.contextmanager
def locked(out: Path):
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


def write_text(path: Path, text: str) -> None:
    """Write a text file atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
