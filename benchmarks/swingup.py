"""The swing-up entries' performance view beside DFKI's TVLQR, and their figures.

For each robot, the nominal case of the protocol (no perturbation) is run with our shipped
entry (``--entry ftsm``, compiled) and with DFKI's TVLQR entry (their ``con_*.py``, through our
engine), and each run is measured: the swing-up time (the protocol's), the control effort
∫u² dt, the actuator's work ∫|u q̇_a| dt, the torque's total variation Σ|Δu| (its smoothness)
and the largest |u|. The figures: ``swingup.png`` (states with the reference, the torques and
the tracker's surface σ) and ``frames.png`` (the pendulum every 0.2 s).

``python -m benchmarks.swingup [--out DIR]`` writes ``DIR/performance.json``,
``DIR/performance.md``, ``DIR/swingup.png`` and ``DIR/frames.png`` (default
``docs/realaigym/swingup``). Needs DFKI's package and the shared DFKI folder (the TVLQR entries).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ftsm_fast.cli import output_folder
from ftsm_fast.cli import run as run_cli

REPO = Path(__file__).resolve().parent.parent
LEADERBOARD = REPO.parent / "shared" / "dfki" / "leaderboard"
ENTRIES = {"pendubot": "con_ilqr_tvlqr_lqr.py", "acrobot": "con_ilqr_tvlqr.py"}
ROBOTS = ("pendubot", "acrobot")


def nominal_run(settings) -> dict:
    """The nominal case of ``settings`` with its states and torques."""
    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.benchmark import run_cases

    case = P.cases(settings.plant(), (P.NOMINAL,), settings.seed)[0]
    (row,) = run_cases(asdict(settings), [asdict(case)], keep_states=True)
    return row


def measures(row: dict, active: int) -> dict:
    """Swing-up time, ∫u² dt, ∫|u q̇_a| dt, Σ|Δu| and max |u| of one run."""
    from ftsm_fast.realaigym.protocol import DT

    u = row["torques"][:, active]
    qd = row["states"][:-1, 2 + active]
    return {"success": bool(row["success"]),
            "swingup_time_s": None if math.isnan(row["swingup_time"]) else row["swingup_time"],
            "effort_N2m2s": float(np.sum(u**2) * DT),
            "work_J": float(np.sum(np.abs(u * qd)) * DT),
            "torque_total_variation_Nm": float(np.sum(np.abs(np.diff(u)))),
            "max_abs_torque_Nm": float(np.max(np.abs(u)))}


def surface(settings, states: np.ndarray) -> np.ndarray:
    """The tracker's σ along ``states`` (DFKI's angles), from its schedule and gains."""
    from ftsm_fast.describe.double_pendulum import Q1_OFFSET
    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.controllers import TrackerLaw, model_of
    from ftsm_fast.realaigym.engine import schedule_at

    law = TrackerLaw(settings.robot, settings.controller, settings.gains, settings.trajectory)
    tr = law.law(settings.plant())
    entry = model_of(settings.robot).trackers[settings.controller]
    g = dict(zip(entry.gain_vector, tr.gains, strict=True))
    row, cursor, out = np.zeros(12), 0, np.zeros(states.shape[0])
    for k, x in enumerate(states):
        cursor = schedule_at(tr.schedule, cursor, k * P.DT, row)
        e = np.array([x[0] + Q1_OFFSET - row[0], x[1] - row[1]])
        ed = x[2:] - row[2:4]
        p, v = row[6:8] @ e, row[8:10] @ ed
        out[k] = p + g["k1"] * abs(p) ** g["gamma_p"] * np.sign(p) + v
    return out


def _figures(runs: dict, folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ftsm_fast.realaigym import protocol as P

    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharex=True)
    for j, robot in enumerate(ROBOTS):
        r = runs[robot]
        t = np.arange(r["ours"]["states"].shape[0]) * P.DT
        ax = axes[:, j]
        for i, name in enumerate(("q1", "q2")):
            ax[0].plot(t, r["ours"]["states"][:, i], label=f"{name} ours")
            ax[0].plot(r["reference"][0], r["reference"][1][:, i], "--", lw=0.8,
                       label=f"{name} reference")
            ax[1].plot(t, r["ours"]["states"][:, 2 + i], label=f"{name}' ours")
        ax[2].plot(t[:-1], r["ours"]["torques"][:, r["active"]], label="ours")
        if "tvlqr" in r:
            ax[2].plot(t[:-1], r["tvlqr"]["torques"][:, r["active"]], lw=0.8, label="TVLQR")
        ax[3].plot(t, r["sigma"])
        ax[0].set_title(robot)
        ax[0].set_ylabel("angle (rad)")
        ax[1].set_ylabel("velocity (rad/s)")
        ax[2].set_ylabel("torque (N m)")
        ax[3].set_ylabel("σ")
        ax[3].set_xlabel("t (s)")
        for a in ax[:3]:
            a.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(folder / "swingup.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2))
    for ax, robot in zip(axes, ROBOTS, strict=True):
        r = runs[robot]
        l1, l2 = r["lengths"]
        st = r["ours"]["states"]
        end = r["ours"]["swingup_time"]
        end = 5.0 if math.isnan(end) else end + 0.6
        ks = np.arange(0, int(end / P.DT), int(0.2 / P.DT))
        for n, k in enumerate(ks):
            q1, q2 = st[k, 0], st[k, 1]
            elbow = np.array([l1 * math.sin(q1), -l1 * math.cos(q1)])
            tip = elbow + [l2 * math.sin(q1 + q2), -l2 * math.cos(q1 + q2)]
            shade = 0.15 + 0.85 * n / max(len(ks) - 1, 1)
            ax.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "-o", ms=3,
                    color=plt.cm.viridis(shade), alpha=shade)
        ax.set_aspect("equal")
        ax.set_title(f"{robot}: every 0.2 s to {end:.1f} s (dark → light)")
    fig.tight_layout()
    fig.savefig(folder / "frames.png", dpi=110)
    plt.close(fig)


def _markdown(table: dict) -> str:
    head = ("| robot | entry | swing-up time (s) | ∫u² dt (N²m²s) | ∫\\|u q̇\\| dt (J) |"
            " Σ\\|Δu\\| (N m) | max \\|u\\| (N m) |\n|---|---|---|---|---|---|---|")
    rows = []
    for robot, entries in table.items():
        for name, m in entries.items():
            t = "—" if m["swingup_time_s"] is None else f"{m['swingup_time_s']:.3f}"
            rows.append(f"| {robot} | {name} | {t} | {m['effort_N2m2s']:.3f} | {m['work_J']:.3f} |"
                        f" {m['torque_total_variation_Nm']:.2f} | {m['max_abs_torque_Nm']:.2f} |")
    return head + "\n" + "\n".join(rows) + "\n"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.swingup",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=output_folder, default=REPO / "docs/realaigym/swingup",
                        help="folder of performance.json, performance.md and the figures")
    return parser


def main() -> int:
    args = build_parser().parse_args()
    from ftsm_fast.realaigym import protocol as P
    from ftsm_fast.realaigym.benchmark import Settings
    from ftsm_fast.realaigym.controllers import model_of
    from ftsm_fast.realaigym.swingup import read_entry
    from ftsm_fast.realaigym.trajectory_file import read_schedule

    runs, table = {}, {}
    for robot in ROBOTS:
        e = read_entry("ftsm", robot)
        ours = Settings(robot, e.tracker, "tracker", e.gains, e.trajectory, e.params,
                        (P.NOMINAL,), 0)
        active = model_of(robot).active[0]
        r = {"ours": nominal_run(ours), "active": active,
             "lengths": ours.plant().l}
        times, states, _, _ = read_schedule(Path(e.trajectory), robot)
        r["reference"] = (times, states)
        r["sigma"] = surface(ours, r["ours"]["states"])
        table[robot] = {"ftsm (ours)": measures(r["ours"], active)}
        entry = LEADERBOARD / robot / "robustness_v2" / ENTRIES[robot]
        if entry.is_file():
            tvlqr = Settings(robot, str(entry), "python", {}, None, None, (P.NOMINAL,), 0)
            r["tvlqr"] = nominal_run(tvlqr)
            table[robot]["TVLQR (DFKI)"] = measures(r["tvlqr"], active)
        runs[robot] = r
        print(robot, json.dumps(table[robot]), flush=True)
    (args.out / "performance.json").write_text(json.dumps(table, indent=2) + "\n")
    (args.out / "performance.md").write_text(_markdown(table))
    _figures(runs, args.out)
    print(f"wrote {args.out}/performance.json, performance.md, swingup.png, frames.png")
    return 0


if __name__ == "__main__":
    run_cli(main)
