"""Monte-Carlo robustness campaigns: a spec (TOML) of controllers × sweep levels × runs, executed
as batches of compiled runs on Dask, streamed to Parquet, summarised with confidence intervals.

One module per job: :mod:`~ftsm_fast.campaign.spec` (the spec and spec.json, validated),
:mod:`~ftsm_fast.campaign.batch` (one batch on a worker), :mod:`~ftsm_fast.campaign.folder`
(batch files, atomic writes, the lock), :mod:`~ftsm_fast.campaign.execute` (Dask),
:mod:`~ftsm_fast.campaign.results` (table, summary, histograms, streamed),
:mod:`~ftsm_fast.campaign.replay` (one run again). The names below are the package's API.

* Spec: :func:`load_campaign` validates every field before any work (docs/campaigns.md).
* Randomness: run i draws its plant and its noise from (seed, i) alone
  (:func:`ftsm_fast.sim.realism.run_seeds`), the same for every controller and sweep level, so the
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

from ftsm_fast.campaign.batch import draw_plants, run_batch
from ftsm_fast.campaign.execute import Progress, check_scheduler_address, run_campaign
from ftsm_fast.campaign.folder import campaign_sha256
from ftsm_fast.campaign.replay import replay_settings, trajectory_row
from ftsm_fast.campaign.results import finish, histograms, summary_markdown, wilson
from ftsm_fast.campaign.spec import (
    Campaign,
    CampaignError,
    campaign_from_dict,
    load_campaign,
    read_campaign,
    read_spec,
)

__all__ = ["Campaign", "CampaignError", "Progress", "campaign_from_dict", "campaign_sha256",
           "check_scheduler_address", "draw_plants", "finish", "histograms", "load_campaign",
           "read_campaign", "read_spec", "replay_settings", "run_batch", "run_campaign",
           "summary_markdown", "trajectory_row", "wilson"]
