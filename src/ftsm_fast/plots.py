"""Figures matching the paper's Figs. 2–12 (PNG, matplotlib's Agg backend).

Every panel states its units; tracking errors are shown as |e| on a log axis (they span 1 rad at
t = 0 down to 1e-6 rad); legends sit to the right of the axes, never on the data.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

#: |e| below this is drawn at this value on the log axis (an exact 0 has no logarithm).
LOG_FLOOR = 1e-12


def _legend(ax, ncol: int = 1) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, ncol=ncol,
              frameon=False, borderaxespad=0.0)


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path.name


def scenario_figures(run, out: Path) -> list[str]:
    """Positions vs reference, tracking errors, manifolds (δ/ĥ1, s, σ) and control inputs."""
    out = Path(out)
    tr, sc = run.traj, run.scenario
    m, n = run.model.m, run.model.n
    idx = run.ref_idx
    prefix = f"{sc.name}_"
    names = []
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for j in range(m):
        ax.plot(tr.t, tr.q[:, j], label=f"q{j + 1}")
    for k, j in enumerate(idx):
        ax.plot(tr.t, tr.q_ref[:, k], "--", lw=0.9, label=f"q{j + 1},d")
    ax.set(xlabel="t (s)", ylabel="joint position (rad)",
           title=f"{sc.name}: joint positions ({sc.figures})")
    _legend(ax)
    names.append(_save(fig, out / f"{prefix}positions.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k, j in enumerate(idx):
        err = np.abs(tr.q[:, j] - tr.q_ref[:, k])
        ax.semilogy(tr.t, np.maximum(err, LOG_FLOOR), lw=0.8, label=f"|e{j + 1}|")
    ax.set(xlabel="t (s)", ylabel="|q − q_d| (rad, log)", title=f"{sc.name}: tracking errors")
    _legend(ax)
    names.append(_save(fig, out / f"{prefix}errors.png"))

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    if sc.free:
        axes[0].plot(tr.t, tr.state[:, 0], label="ĥ1")
        axes[0].set(ylabel="ĥ1 (rad/s²)", title=f"{sc.name}: (a) estimate of h1, (b) s1, (c) σ3")
        _legend(axes[0])
        blocks = [(1, tr.block("s1"), "s1", "rad"), (2, tr.block("sigma3"), "σ3", "rad")]
    else:
        delta = tr.block("delta")
        for k in range(n):
            axes[0].plot(tr.t, delta[:, k], label=f"δ{k + 1}")
        axes[0].set(ylabel="δ (rad/s)",
                    title=f"{sc.name}: (a) auxiliary δ, (b) GSMC s, (c) FTSM σ2")
        _legend(axes[0])
        blocks = [(1, tr.block("s"), "s", "rad"), (2, tr.block("sigma"), "σ2", "rad")]
    for row, data, label, unit in blocks:
        for k in range(data.shape[1]):
            axes[row].plot(tr.t, data[:, k], label=f"{label}, joint {idx[k] + 1}")
        axes[row].set(ylabel=f"{label} ({unit})")
        _legend(axes[row])
    axes[-1].set(xlabel="t (s)")
    names.append(_save(fig, out / f"{prefix}manifolds.png"))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k in range(n):
        ax.plot(tr.t, tr.u[:, k], lw=0.6, label=f"u{run.model.active[k] + 1}")
    ax.set(xlabel="t (s)", ylabel="joint torque (N·m)", title=f"{sc.name}: control inputs")
    _legend(ax)
    names.append(_save(fig, out / f"{prefix}control.png"))
    return names


def chattering_figure(sign_run, implicit_run, out: Path) -> str:
    """u over 50 ms after convergence: sign() at the sample rate against the implicit law."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ax, run, label in ((axes[0], sign_run, "sign (paper)"),
                           (axes[1], implicit_run, "implicit (Acary–Brogliato)")):
        tr = run.traj
        window = (tr.t >= 5.0) & (tr.t < 5.05)
        for k in range(run.model.n):
            ax.plot(tr.t[window], tr.u[window, k], lw=0.8, label=f"u{k + 1}")
        ax.set(ylabel="joint torque (N·m)", title=f"{run.scenario.name}: control input, {label}")
        _legend(ax)
    axes[-1].set(xlabel="t (s)")
    return _save(fig, Path(out) / f"{sign_run.scenario.name}_chattering.png")


def mujoco_figure(cmp: dict, ours, out: Path) -> str:
    """Joint positions in MuJoCo against our simulator and the reference."""
    mj = cmp["run"]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for j in range(mj.q.shape[1]):
        ax.plot(mj.t, mj.q[:, j], lw=1.6, label=f"q{j + 1} MuJoCo")
        ax.plot(ours.traj.t, ours.traj.q[:, j], "--", lw=0.9, label=f"q{j + 1} ours")
    for k in range(mj.q_ref.shape[1]):
        ax.plot(mj.t, mj.q_ref[:, k], ":", lw=0.9, color="k",
                label="reference" if k == 0 else None)
    ax.set(xlabel="t (s)", ylabel="joint position (rad)",
           title=f"{cmp['scenario']} in MuJoCo, controller {cmp['controller']}")
    _legend(ax)
    return _save(fig, Path(out) / f"{cmp['scenario']}_mujoco.png")


def campaign_figures(summary: dict, histograms: dict, out: Path) -> list[str]:
    """A campaign's figures: success rate vs sweep level per controller (95 % Wilson intervals
    as error bars), and histograms of the RMS tracking error and of max |u| per controller
    (``histograms``: per metric, (bin edges or None, {controller: (counts, finite runs)}), as
    :func:`ftsm_fast.campaign.histograms` counts them)."""
    out = Path(out)
    spec = summary["campaign"]
    names = []
    fig, ax = plt.subplots(figsize=(7, 3.6))
    swept = spec["sweep_field"] is not None
    for ctrl in spec["controllers"]:
        rows = [g for g in summary["groups"] if g["controller"] == ctrl]
        x = [g["level"] if swept else 0.0 for g in rows]
        p = np.array([g["success_rate"] for g in rows])
        lo = np.array([g["wilson95"][0] for g in rows])
        hi = np.array([g["wilson95"][1] for g in rows])
        ax.errorbar(x, p, yerr=[np.maximum(p - lo, 0.0), np.maximum(hi - p, 0.0)], marker="o",
                    capsize=3, label=ctrl)
    ax.set_xlabel(spec["sweep_field"] if swept else "(no sweep)")
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"{spec['scenario']} on {spec['model']}: {spec['runs']} runs per point,"
                 f" success = RMS error < {spec['success_rms']:g} rad")
    _legend(ax)
    names.append(_save(fig, out / "success_rate.png"))
    for metric, label, log in (("rms_error", "RMS tracking error over the second half (rad)",
                                True), ("max_abs_u", "max |u| (N·m)", False)):
        edges, counts = histograms[metric]
        fig, ax = plt.subplots(figsize=(7, 3.6))
        if edges is not None:
            for ctrl in spec["controllers"]:
                hist, finite = counts[ctrl]
                ax.stairs(hist, edges, label=f"{ctrl} ({finite} finite)")
            if log:
                ax.set_xscale("log")
        if metric == "rms_error":
            ax.axvline(spec["success_rms"], color="k", lw=0.8, ls="--",
                       label=f"success_rms = {spec['success_rms']:g}")
        ax.set_xlabel(label)
        ax.set_ylabel("runs (all levels)")
        _legend(ax)
        names.append(_save(fig, out / f"hist_{metric}.png"))
    return names
