"""DFKI's trajectory CSV (their ``save_trajectory``/``load_trajectory``): what a swing-up
entry's ``trajectory.csv`` holds, written and read with every error naming the file and the
column."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import ROBOTS

#: DFKI's trajectory CSV header (their ``save_trajectory``): states, torques, the TVLQR gain
#: rows K1·, K2· of torque 1, 2 and the feedforward corrections k1, k2 (0 here).
CSV_COLUMNS = ("time", "pos1", "pos2", "vel1", "vel2", "tau1", "tau2",
               "K11", "K12", "K13", "K14", "K21", "K22", "K23", "K24", "k1", "k2")


def write_trajectory(path: Path, robot: str, times, states, torques, gains) -> None:
    """DFKI's trajectory CSV (:data:`CSV_COLUMNS`): the actuated joint's torque and gain row,
    the passive joint's zero."""
    a = 1 - ROBOTS[robot]
    tau = np.zeros((times.size, 2))
    tau[:, a] = torques
    K = np.zeros((times.size, 8))
    K[:, 4 * a:4 * a + 4] = gains
    table = np.column_stack([times, states, tau, K, np.zeros((times.size, 2))])
    np.savetxt(path, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="",
               fmt="%.17g")


def read_schedule(path: Path, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray]:
    """(times, states (K, 4), torques (K,), gains (K, 4)) of the actuated joint from DFKI's
    trajectory CSV; every error names the file and the column."""
    import pandas as pd

    try:
        table = pd.read_csv(path, skipinitialspace=True)
    except (OSError, ValueError) as exc:
        raise SpecError(f"trajectory {path}: cannot read it ({exc})") from None
    a = 1 - ROBOTS[robot]
    need = ("time", "pos1", "pos2", "vel1", "vel2", f"tau{a + 1}")
    missing = [c for c in need if c not in table.columns]
    if missing:
        raise SpecError(f"trajectory {path}: no column {', '.join(missing)} (DFKI's format:"
                        f" {', '.join(CSV_COLUMNS)})")
    values = table[list(need)].to_numpy(float)
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise SpecError(f"trajectory {path}: a non-finite value in row {row + 1}")
    if np.any(np.diff(values[:, 0]) <= 0):
        raise SpecError(f"trajectory {path}: column 'time' must increase")
    cols = [f"K{a + 1}{j}" for j in range(1, 5)]
    gains = table[cols].to_numpy(float) if all(c in table.columns for c in cols) else None
    return values[:, 0], values[:, 1:5], values[:, 5], gains
