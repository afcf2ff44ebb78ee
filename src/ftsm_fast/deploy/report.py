"""The report of a ``deploy franka`` run: what each mode measured, the model check, the files.

``DIR/report.json`` holds one entry per mode under ``runs`` (the controller first, then the
baselines) and, at the top level, the controller's own figures under the keys the issue fixed:
``cycles``, ``command_success_rate`` (min, mean over every cycle after the first: the first state
precedes any command), ``rms_rad`` (per joint and overall, tracked joints only, rad),
``compute_ns`` (median, p99, p99_9, max: from ``readOnce``'s return to ``writeOnce``'s return,
every cycle but the last, whose ``writeOnce`` waits for the end of the motion;
``ours_ns`` the same up to the call of ``writeOnce``: the part that is ours),
``faults`` and ``model_check_rel``. ``DIR/report.md`` is its table; the figures are the tracking
errors, the torques sent and the compute times of each mode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftsm_fast.core.loader import Model, load_model
from ftsm_fast.core.outputs import json_text


def _percentiles(ns: np.ndarray) -> dict:
    return {"median": float(np.median(ns)), "p99": float(np.percentile(ns, 99)),
            "p99_9": float(np.percentile(ns, 99.9)), "max": float(ns.max())}


def run_summary(log, guard, trajectory, passive: tuple[int, ...]) -> dict:
    """The figures of one mode's run (``log``: :class:`ftsm_fast.deploy.franka.Log`)."""
    n = log.cycles
    if n == 0:
        return {"cycles": 0, "faults": log.faults}
    moving = np.flatnonzero(trajectory.moving)
    e = log.q[:n] - log.q_ref[:n]
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    # the last cycle's writeOnce carries motion_finished and waits for the robot to end the
    # motion: not a control cycle
    cut = max(n - 1, 1)
    c, ours = log.compute_ns[:cut], log.ours_ns[:cut]
    parts = {"state_in": log.state_ns[:cut], "control": log.control_ns[:cut],
             "command_out": ours - log.state_ns[:cut] - log.control_ns[:cut]}
    rates = log.success[1:n] if n > 1 else log.success[:n]
    elapsed = float(log.t[n - 1])
    out = {
        "cycles": n,
        "robot_time_s": elapsed,
        "wall_s": log.wall_s,
        "real_time_factor": elapsed / log.wall_s if log.wall_s > 0 else None,
        "command_success_rate": {"min": float(rates.min()), "mean": float(rates.mean())},
        "rms_rad": {"per_joint": [float(rms[i]) if i in moving else None
                                  for i in range(len(rms))],
                    "overall": float(np.sqrt(np.mean(e[:, moving] ** 2)))},
        "max_abs_error_rad": float(np.abs(e[:, moving]).max()),
        "compute_ns": _percentiles(c),
        "ours_ns": _percentiles(ours),
        # its parts: the state into arrays, the control, the command object
        "ours_parts_ns": {name: _percentiles(v) for name, v in parts.items()},
        "saturations": {"per_joint": guard.saturated.tolist(),
                        "total": int(guard.saturated.sum()),
                        # the share of the control cycles in which the guard clipped the joint
                        "share_per_joint": (guard.saturated / max(n - 1, 1)).tolist()},
        "faults": log.faults,
        "home": trajectory.home.tolist(),
    }
    if passive:
        q0 = log.q[0]
        out["passive"] = [{"joint": j + 1, "excursion_rad": [float((log.q[:n, j] - q0[j]).min()),
                                                             float((log.q[:n, j] - q0[j]).max())],
                           "max_speed_rad_s": float(np.abs(log.qd[:n, j]).max())}
                          for j in passive]
    return out


def model_check(model: Model, robot_model, states: list) -> dict:
    """Our M, C q̇ (and g where the robot reports a gravity vector) against libfranka's Model at
    the robot ``states`` a run kept: the largest difference relative to the largest entry of ours
    over all states. libfranka's model is the robot's URDF, which has no rotor inertia: ours is
    evaluated at armature 0."""
    note = ("ours at armature 0 (libfranka's URDF model has no rotor inertia); gravity only where"
            " the robot reports a gravity vector (O_ddP_O)")
    if robot_model is None:  # the lockstep FR3 has no libfranka Model
        note = "no libfranka Model (the lockstep FR3): not checked"
    if not states or robot_model is None:
        return {"mass": None, "coriolis": None, "gravity": None, "states": 0, "note": note}
    m = model.m
    names = [n for n in model.param_names if n.startswith("ia")]
    rigid = load_model(model.folder, params={n: 0.0 for n in names})
    worst = {"mass": [0.0, 0.0], "coriolis": [0.0, 0.0], "gravity": [0.0, 0.0]}
    gravity_known = False
    for state in states:
        q, qd = np.array(state.q), np.array(state.dq)
        M = np.array(robot_model.mass(state)).reshape(m, m, order="F")
        pairs = [("mass", M, rigid.mass_matrix(q)),
                 ("coriolis", np.array(robot_model.coriolis(state)), rigid.coriolis(q, qd) @ qd)]
        if np.any(np.array(state.O_ddP_O) != 0.0):
            gravity_known = True
            pairs.append(("gravity", np.array(robot_model.gravity(state)), rigid.gravity(q)))
        for key, theirs, ours in pairs:
            worst[key][0] = max(worst[key][0], float(np.abs(theirs - ours).max()))
            worst[key][1] = max(worst[key][1], float(np.abs(ours).max()))
    rel = {key: (diff / scale if scale > 0 else diff) for key, (diff, scale) in worst.items()}
    return {"mass": rel["mass"], "coriolis": rel["coriolis"],
            "gravity": rel["gravity"] if gravity_known else None, "states": len(states),
            "note": note}


#: A joint clipped by the guard in more than this share of the cycles is warned of: the limit,
#: not the law, then shapes its command.
SATURATION_WARNING = 0.05


def _worst_share(run: dict) -> str:
    shares = run["saturations"].get("share_per_joint", [])
    if not shares or max(shares) == 0:
        return "—"
    j = max(range(len(shares)), key=shares.__getitem__)
    return f"{100 * shares[j]:.0f} % on joint {j + 1}"


def saturation_warnings(summary: dict) -> list[str]:
    """A line per mode whose guard clipped some joint in more than
    :data:`SATURATION_WARNING` of the cycles, naming the joints and their shares."""
    out = []
    for mode, r in summary["runs"].items():
        shares = r.get("saturations", {}).get("share_per_joint", [])
        high = [(j + 1, x) for j, x in enumerate(shares) if x > SATURATION_WARNING]
        if high:
            out.append(f"warning: {mode}: the guard clipped the torque or its rate in"
                       f" {', '.join(f'{100 * x:.0f} % (joint {j})' for j, x in high)} of the"
                       f" cycles (above {100 * SATURATION_WARNING:g} %): the robot's limits, not"
                       " the law, shaped the command; on a real arm deploy a continuous switching"
                       " law (--controller step_implicit, docs/deploy.md)")
    return out


def report(runs: dict, check: dict, settings: dict) -> dict:
    """The whole report: the controller's run (the first of ``runs``) at the top level."""
    first = runs[next(iter(runs))]
    keys = ("cycles", "command_success_rate", "rms_rad", "max_abs_error_rad", "compute_ns",
            "ours_ns", "saturations", "faults", "real_time_factor", "passive")
    return {**{k: first[k] for k in keys if k in first}, "model_check_rel": check,
            "settings": settings, "runs": runs}


def _parts(r: dict) -> str:
    """The medians of ours' parts (a report written before they were recorded has none)."""
    parts = r.get("ours_parts_ns")
    if not parts:
        return "—"
    return " / ".join(f"{parts[k]['median'] / 1e3:.1f}" for k in ("state_in", "control",
                                                                   "command_out"))


def _fmt(x, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def markdown(summary: dict) -> str:
    """``report.md``: one row per mode, the model check, the settings."""
    s = summary["settings"]
    lines = [f"# deploy franka: {s['controller']} on {s['model']} at {s['host']}"
             f"{' (franka-sim)' if s['sim'] else ''}", "",
             f"Reference: home + r(t) {s['amp']:g} sin({s['omega']:.4g} t) on every tracked joint,"
             f" {s['duration']:g} s, ramp {s['ramp']:g} s in and out.", "",
             "| mode | cycles | RMS [rad] | max abs e [rad] | success min / mean |"
             " compute median / p99.9 / max [µs] | of it ours: median / p99.9 [µs] |"
             " ours' medians: state in / control / command out [µs] |"
             " saturated entries (worst joint's share) | faults |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for mode, r in summary["runs"].items():
        if not r["cycles"]:
            lines.append(f"| {mode} | 0 | — | — | — | — | — | — | — | {len(r['faults'])} |")
            continue
        c, o, sr = r["compute_ns"], r["ours_ns"], r["command_success_rate"]
        lines.append(f"| {mode} | {r['cycles']} | {r['rms_rad']['overall']:.3g} |"
                     f" {r['max_abs_error_rad']:.3g} | {sr['min']:.3f} / {sr['mean']:.4f} |"
                     f" {c['median'] / 1e3:.1f} / {c['p99_9'] / 1e3:.1f} / {c['max'] / 1e3:.1f} |"
                     f" {o['median'] / 1e3:.1f} / {o['p99_9'] / 1e3:.1f} |"
                     f" {_parts(r)} |"
                     f" {r['saturations']['total']} ({_worst_share(r)}) | {len(r['faults'])} |")
    for mode, r in summary["runs"].items():
        for f in r["faults"]:
            at = "" if f["t"] is None else f" (t = {f['t']:.3f} s)"
            lines.append(f"\n- {mode}: fault at cycle {f['cycle']}{at}: {f['fault']}")
        for p in r.get("passive", []):
            lines.append(f"\n- {mode}: passive joint {p['joint']} moved"
                         f" {p['excursion_rad'][0]:.3g} … {p['excursion_rad'][1]:.3g} rad"
                         f" (max |q̇| {p['max_speed_rad_s']:.3g} rad/s)")
    mc = summary["model_check_rel"]
    lines += ["", f"Model check against libfranka's Model at {mc['states']} visited states"
              f" (relative): M {_fmt(mc['mass'], '.2e')}, C q̇ {_fmt(mc['coriolis'], '.2e')},"
              f" g {_fmt(mc['gravity'], '.2e')} ({mc['note']}).", ""]
    return "\n".join(lines)


def figures(logs: dict, out: Path) -> list[str]:
    """Per mode: tracking error and torque sent per joint, and the compute-time histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for mode, log in logs.items():
        n = log.cycles
        if n == 0:
            continue
        fig, axes = plt.subplots(3, 1, figsize=(8, 9))
        t = log.t[:n]
        axes[0].plot(t, log.q[:n] - log.q_ref[:n])
        axes[0].set(ylabel="q − q_d [rad]", title=f"{mode}: tracking error per joint")
        axes[1].plot(t, log.tau[:n])
        axes[1].set(ylabel="q_d [rad]" if mode == "impedance" else "τ sent [N m]",
                    xlabel="robot time [s]")
        axes[2].hist(log.compute_ns[:n] / 1e3, bins=100)
        axes[2].set(xlabel="compute per cycle [µs]", ylabel="cycles", yscale="log")
        fig.tight_layout()
        name = f"deploy_{mode}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        written.append(name)
    return written


def write(out: Path, summary: dict, logs: dict) -> list[str]:
    """Write ``report.json``, ``report.md`` and the figures into ``out``; return the names."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json_text(summary))
    (out / "report.md").write_text(markdown(summary))
    return ["report.json", "report.md", *figures(logs, out)]
