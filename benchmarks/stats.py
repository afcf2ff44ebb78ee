"""Latency statistics, control rates and deadline misses."""

from __future__ import annotations

import numpy as np

#: Control-rate budgets for deadline misses: name → ns per sample.
BUDGETS = {"1kHz": 1e6, "4kHz": 2.5e5, "10kHz": 1e5}


def summarize(lat_ns: np.ndarray) -> dict:
    """median/p99/p99.9/max ns, the control rate sustained at the median and at p99.9, jitter."""
    lat = np.asarray(lat_ns, dtype=np.float64)
    med, p99, p999 = np.percentile(lat, [50, 99, 99.9])
    return {
        "samples": int(lat.size), "median_ns": float(med), "p99_ns": float(p99),
        "p999_ns": float(p999), "max_ns": float(lat.max()),
        "khz_at_median": 1e6 / med, "khz_at_p999": 1e6 / p999,
        "jitter_ns": float(np.std(lat)), "p999_minus_median_ns": float(p999 - med),
        "deadline_misses": {k: int(np.count_nonzero(lat > v)) for k, v in BUDGETS.items()},
    }
