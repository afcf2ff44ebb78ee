"""What a tune optimises: metrics of a trial's runs (pooled over its sweep levels), from the
campaign table's columns (docs/campaigns.md)."""

from __future__ import annotations

import numpy as np

from ftsm_fast.campaign.results import wilson

#: Objective name → (direction, meaning).
OBJECTIVES = {
    "success_lower": ("maximize", "Wilson 95 % lower bound of the success rate"),
    "rms_p95": ("minimize", "95th percentile of the RMS tracking error over the second half"
                            " (rad; a run that did not finish counts as infinite)"),
    "tv_u_median": ("minimize", "median total variation of u, summed over the joints (N·m):"
                                " chattering"),
    "max_abs_u_p95": ("minimize", "95th percentile of max |u| (N·m)"),
}
#: The columns of a batch the metrics read.
COLUMNS = ("success", "diverged", "rms_error", "u_total_variation", "max_abs_u")


def _quantile(x: np.ndarray, q: float) -> float:
    """A sample quantile that is one of the runs' values (no interpolation between a finite
    and an infinite value); a value that is not finite counts as +∞."""
    return float(np.quantile(np.where(np.isfinite(x), x, np.inf), q, method="inverted_cdf"))


def metrics(columns: dict[str, np.ndarray]) -> dict[str, float]:
    """The metrics of a set of runs (``columns``: :data:`COLUMNS` as arrays of one length):
    runs, successes, success rate with its Wilson 95 % interval, diverged runs, and every
    objective of :data:`OBJECTIVES`."""
    success = np.asarray(columns["success"], bool)
    n, k = int(success.size), int(success.sum())
    lo, hi = wilson(k, n)
    return {"runs": n, "successes": k, "success_rate": k / n, "success_lower": lo,
            "success_upper": hi, "diverged": int(np.sum(columns["diverged"])),
            "rms_p95": _quantile(columns["rms_error"], 0.95),
            "tv_u_median": _quantile(columns["u_total_variation"], 0.5),
            "max_abs_u_p95": _quantile(columns["max_abs_u"], 0.95)}
