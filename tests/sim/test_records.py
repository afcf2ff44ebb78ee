"""``simulate --save`` and ``Trajectory.to_dataframe``: every recorded signal comes back from
each file format exactly as the run recorded it, under the names and units the signal table
gives (a joint's units from its kind, a diagnostic's from the registry's meaning)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ftsm_fast import run_scenario
from ftsm_fast.sim.records import _joint_unit, save, signals


@pytest.fixture(scope="module")
def run_b():
    return run_scenario("B", duration=0.05)


def _expected(traj) -> dict[str, np.ndarray]:
    """The columns read straight from the trajectory's arrays, by their documented names."""
    out = {"t": traj.t, "fault": traj.fault}
    for i in range(3):
        out[f"q{i + 1}"], out[f"qd{i + 1}"] = traj.q[:, i], traj.qd[:, i]
        out[f"q_ref{i + 1}"] = traj.q_ref[:, i]                 # law 58 tracks every joint
        out[f"q_meas{i + 1}"], out[f"qd_meas{i + 1}"] = traj.y[:, i], traj.y[:, 3 + i]
        out[f"s1_{i + 1}"] = traj.block("s1")[:, i]
        out[f"sigma3_{i + 1}"] = traj.block("sigma3")[:, i]
    for k, joint in enumerate((1, 2)):                          # joints 1 and 2 are driven
        out[f"u{joint}"], out[f"u_cmd{joint}"] = traj.u[:, k], traj.u_cmd[:, k]
    out["rcond"], out["h1_hat"] = traj.block("rcond")[:, 0], traj.state[:, 0]
    return out


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".parquet"])
def test_saved_signals_are_the_recorded_ones_with_their_units(run_b, suffix, tmp_path):
    path = save(run_b.traj, tmp_path / f"b{suffix}", {"scenario": "B"})
    if suffix == ".npz":
        data = np.load(path)
        got = {k: data[k] for k in data.files if k != "metadata"}
        meta = json.loads(str(data["metadata"]))
    elif suffix == ".csv":
        header = path.read_text(encoding="utf-8").splitlines()[0].split(",")  # on any locale
        table = np.loadtxt(path, delimiter=",", skiprows=1)
        names = [h.split(" [")[0] for h in header]
        got = {n: table[:, k] for k, n in enumerate(names)}
        meta = {"units": {h.split(" [")[0]: h.split(" [")[1][:-1] for h in header},
                "metadata": {"scenario": "B"}}
    else:
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        got = {n: table[n].to_numpy() for n in table.column_names}
        meta = json.loads(table.schema.metadata[b"ftsm_fast"])
    for name, values in _expected(run_b.traj).items():
        np.testing.assert_array_equal(got[name], values, err_msg=name)  # %.17g: exact
    assert meta["metadata"] == {"scenario": "B"}
    units = meta["units"]
    assert (units["t"], units["q1"], units["qd2"], units["u1"]) == ("s", "rad", "rad/s", "N m")
    assert (units["s1_1"], units["sd1_3"], units["h1_hat"], units["rcond"]) == \
        ("rad", "rad/s", "rad/s²", "1")
    assert set(got) == {name for name, _, _ in signals(run_b.traj)}


def test_dataframe_has_every_signal_and_the_units(run_b):
    frame = run_b.traj.to_dataframe()
    for name, values in _expected(run_b.traj).items():
        np.testing.assert_array_equal(frame[name].to_numpy(), values, err_msg=name)
    assert frame.attrs["units"]["sigma3_1"] == "rad" and frame.attrs["units"]["u2"] == "N m"


def test_a_prismatic_joint_is_in_metres_and_newtons():
    assert [_joint_unit("prismatic", u) for u in ("rad", "rad/s", "rad/s²", "N m")] == \
        ["m", "m/s", "m/s²", "N"]
    assert _joint_unit("revolute", "N m") == "N m"


def test_save_refuses_an_unknown_format_before_the_run(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftsm_fast", "simulate", "A1", "--save",
                           str(tmp_path / "run.txt")], capture_output=True, text=True)
    assert proc.returncode == 2 and "--save" in proc.stderr and ".parquet" in proc.stderr


def test_a_one_joint_robots_blocks_keep_their_joint_number():
    """A block's size does not say whether it is per joint: a robot tracking one joint has
    one-entry s and z blocks, still per joint (named after it, in its units)."""
    from ftsm_fast.sim.simulate import Trajectory

    N = 4
    traj = Trajectory(np.arange(N) * 1e-3, np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 1)),
                      np.zeros((N, 1)), np.zeros((N, 2)), np.zeros((N, 2)), np.zeros(N, int),
                      (("s", 1), ("rcond", 1)), joint_kinds=("revolute", "prismatic"),
                      ref_idx=(1,), active=(1,), state_layout=(("z", 1), ("delta_prev", 1)),
                      meanings={"s": "sliding variable (rad)", "rcond": "conditioning",
                                "z": "observer state (rad/s)", "delta_prev": "δ (rad/s)"},
                      per_joint=("s", "z", "delta_prev"))
    units = {name: unit for name, _, unit in signals(traj)}
    assert units["s2"] == "m" and units["z2"] == "m/s" and units["delta_prev2"] == "m/s"
    assert units["rcond"] == "1" and units["q_ref2"] == "m" and units["u2"] == "N"


def test_save_every_n_keeps_every_nth_sample_and_the_command_says_the_size(tmp_path, capsys):
    from ftsm_fast.__main__ import main

    path = tmp_path / "a1.csv"
    assert main(["simulate", "A1", "--duration", "0.1", "--save", str(path), "--save-every",
                 "10"]) == 0
    err = capsys.readouterr().err
    rows = path.read_text().splitlines()[1:]
    assert len(rows) == 100 and f"signals: {path} (100 samples, " in err and " MB" in err
    t = [float(r.split(",")[0]) for r in rows[:3]]
    assert t == pytest.approx([0.0, 1e-3, 2e-3])
