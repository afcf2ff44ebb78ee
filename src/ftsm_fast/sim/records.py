"""A run's recorded signals as named columns with units, kept as files you can read anywhere.

:func:`signals` lists every column of a :class:`ftsm_fast.sim.simulate.Trajectory` (time, q, q̇, the
reference, u, the controller's torque before its limit, the measured q and q̇, every
diagnostics and state entry, the fault code) with its unit; :func:`save` writes them as
``.npz`` (NumPy), ``.csv`` (units in the header: ``q1 [rad]``) or ``.parquet`` (Apache Arrow;
units and the run's settings in the schema's metadata), and :func:`to_dataframe` gives pandas.
Joints are numbered from 1, as in the paper; a prismatic joint's units are m, m/s and N.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

#: The file formats of :func:`save`, by suffix.
FORMATS = (".npz", ".csv", ".parquet")

_UNIT = re.compile(r"\(([^()]*)\)\s*$")
#: What a unit in a column header may hold (no comma, no brackets: the CSV header stays one
#: field per column).
_PLAIN_UNIT = re.compile(r"[^,()\[\]]+")


def _joint_unit(kind: str, revolute: str) -> str:
    """``revolute``'s unit for a joint of ``kind`` (rad → m and N m → N on a prismatic one)."""
    if kind != "prismatic":
        return revolute
    return revolute.replace("N m", "N").replace("rad", "m")


def signals(traj) -> list[tuple[str, np.ndarray, str]]:
    """(column name, values (N,), unit) of every recorded signal of ``traj``, in a fixed order:
    ``t``, ``q<i>``, ``qd<i>``, ``q_ref<i>``, ``u<i>``, ``u_cmd<i>``, ``q_meas<i>``,
    ``qd_meas<i>``, the diagnostics blocks (``sigma<i>``, ``s1_<i>``, ``rcond``, …), the state
    blocks (``z<i>``, …) and ``fault``; ``<i>`` is the joint's number (from 1)."""
    kinds = traj.joint_kinds or ("revolute",) * traj.q.shape[1]
    m = len(kinds)
    out = [("t", traj.t, "s")]
    joints = range(m)
    for name, values, unit in (("q", traj.q, "rad"), ("qd", traj.qd, "rad/s")):
        out += [(f"{name}{i + 1}", values[:, i], _joint_unit(kinds[i], unit)) for i in joints]
    ref_idx = traj.ref_idx or tuple(range(traj.q_ref.shape[1]))
    out += [(f"q_ref{i + 1}", traj.q_ref[:, k], _joint_unit(kinds[i], "rad"))
            for k, i in enumerate(ref_idx)]
    active = traj.active or tuple(range(traj.u.shape[1]))
    for name, values in (("u", traj.u), ("u_cmd", traj.u_cmd)):
        if values is not None:
            out += [(f"{name}{i + 1}", values[:, k], _joint_unit(kinds[i], "N m"))
                    for k, i in enumerate(active)]
    if traj.y is not None:
        for offset, (name, unit) in ((0, ("q_meas", "rad")), (m, ("qd_meas", "rad/s"))):
            out += [(f"{name}{i + 1}", traj.y[:, offset + i], _joint_unit(kinds[i], unit))
                    for i in joints]
    for values, layout in ((traj.diag, traj.diag_layout), (traj.state, traj.state_layout)):
        start = 0
        for block, size in layout:
            found = _UNIT.search(traj.meanings.get(block, ""))
            unit = found.group(1) if found else "1"
            if not _PLAIN_UNIT.fullmatch(unit):
                raise ValueError(f"the unit {unit!r} of {block} cannot be a column's header")
            joint_of = ref_idx if size == len(ref_idx) else active
            for k in range(size):
                if block not in traj.per_joint:
                    out.append((block if size == 1 else f"{block}{k + 1}",
                                values[:, start + k], unit))
                    continue
                sep = "_" if block[-1].isdigit() else ""  # s1 of joint 2: s1_2
                out.append((f"{block}{sep}{joint_of[k] + 1}", values[:, start + k],
                            _joint_unit(kinds[joint_of[k]], unit)))
            start += size
    out.append(("fault", traj.fault, "1"))
    return out


def save(traj, path: str | Path, metadata: dict | None = None, every: int = 1) -> Path:
    """Write every signal of ``traj`` to ``path`` (``.npz``, ``.csv`` or ``.parquet``, by its
    suffix) with the units and ``metadata`` (a JSON-able dict: the run's settings), every
    ``every``-th sample (the first included); return it. ``.parquet`` needs pyarrow (the
    ``[io]`` or ``[campaign]`` extra)."""
    path = Path(path)
    if path.suffix not in FORMATS:
        raise ValueError(f"--save {path}: the format is chosen by the suffix, one of"
                         f" {', '.join(FORMATS)}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"--save-every must be a whole number >= 1, got {every!r}")
    columns = [(name, v[::every], unit) for name, v, unit in signals(traj)]
    metadata = dict(metadata or {}, **({"save_every": every} if every > 1 else {}))
    units = {name: unit for name, _, unit in columns}
    meta = json.dumps({"units": units, "metadata": metadata or {}}, default=float)
    if path.suffix == ".npz":
        np.savez(path, metadata=np.array(meta), **{name: v for name, v, _ in columns})
    elif path.suffix == ".csv":
        header = ",".join(f"{name} [{unit}]" for name, _, unit in columns)
        table = np.column_stack([v.astype(float) for _, v, _ in columns])
        np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g",
                   encoding="utf-8")  # the units hold non-ASCII (rad/s²) on every machine
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({name: v for name, v, _ in columns})
        pq.write_table(table.replace_schema_metadata({"ftsm_fast": meta}), path)
    return path


def to_dataframe(traj):
    """Every signal of ``traj`` as a pandas DataFrame; the units in ``df.attrs["units"]``."""
    import pandas as pd

    columns = signals(traj)
    frame = pd.DataFrame({name: v for name, v, _ in columns})
    frame.attrs["units"] = {name: unit for name, _, unit in columns}
    return frame
