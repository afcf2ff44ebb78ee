"""Replaying one run of a campaign exactly: its drawn plant, its noise seed, and the table's
metrics recomputed from its trajectory."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ftsm_fast.campaign.batch import draw_plants
from ftsm_fast.campaign.results import finite_or_none
from ftsm_fast.campaign.spec import (
    Campaign,
    CampaignError,
    manifest_sha256,
    model_of,
    read_campaign,
)


def trajectory_row(c: Campaign, run) -> dict:
    """The campaign table's metrics of a replayed run (:class:`ftsm_fast.sim.experiments.Run`),
    computed from its recorded trajectory as the compiled loop accumulates them."""
    tr = run.traj
    e = tr.q[:, run.ref_idx] - tr.q_ref
    k = np.arange(len(tr.t))
    late = 2 * k >= len(k) - 1  # the second half: t_k >= t_end / 2
    rms_joint = np.sqrt(np.mean(e[late] ** 2, axis=0))
    rms = float(np.sqrt(np.mean(rms_joint ** 2)))
    bad = np.nonzero(~(np.abs(e).max(axis=1) < c.settle_tol))[0]
    t_settle = 0.0 if bad.size == 0 else (math.nan if bad[-1] == len(k) - 1
                                         else float((bad[-1] + 1) / c.rate))
    row = {"success": rms < c.success_rms, "rms_error": rms}
    row.update({f"rms_error_q{j + 1}": float(v) for j, v in zip(run.ref_idx, rms_joint,
                                                                strict=True)})
    row.update(max_abs_u=float(np.abs(tr.u).max()), t_settle=finite_or_none(t_settle),
               u_total_variation=float(np.abs(np.diff(tr.u, axis=0)).sum()))
    return row


def replay_settings(out: str | Path, run_id: str) -> tuple[Campaign, str, int, np.ndarray, dict]:
    """(campaign, controller, level, plant parameters (P,), realism options with the run's
    noise seed) of run ``run_id`` = ``CONTROLLER/LEVEL/RUN`` of the campaign in ``out``."""
    c = read_campaign(out)
    model = model_of(c.model)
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
