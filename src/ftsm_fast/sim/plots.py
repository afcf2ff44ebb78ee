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

from ftsm_fast.sim.realism import sweep_unit  # noqa: E402

#: |e| below this is drawn at this value on the log axis (an exact 0 has no logarithm).
LOG_FLOOR = 1e-12


def _legend(ax, ncol: int = 1) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, ncol=ncol,
              frameon=False, borderaxespad=0.0)


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path.name


#: Up to this many joints share one axis; more get one small panel each.
SHARED_AXIS_JOINTS = 3
#: The band |σ| < this is drawn on the manifolds (the convergence band of Section IV's figures).
BAND = 0.01
#: Linear part of the manifolds' symmetric log axis: chattering of a few 1e-5 rad stays visible.
SYMLOG_LINEAR = 1e-5


def _colour(joint: int) -> str:
    """One colour per joint (0-based) in every figure: its signal solid, its reference dashed."""
    return f"C{joint % 10}"


def _joint_axes(count: int, title: str, width: float = 7.0):
    """(figure, one axis per joint) for more than SHARED_AXIS_JOINTS joints, else (figure,
    [one shared axis] * count): small multiples instead of overlapping curves."""
    if count <= SHARED_AXIS_JOINTS:
        fig, ax = plt.subplots(figsize=(width, 3.6))
        return fig, [ax] * count, True
    cols = 2 if count <= 4 else 3
    rows = -(-count // cols)
    fig, grid = plt.subplots(rows, cols, figsize=(width + 2, 1.9 * rows + 0.6), sharex=True,
                             squeeze=False)
    for extra in grid.flat[count:]:
        extra.set_visible(False)
    fig.suptitle(title)
    return fig, list(grid.flat[:count]), False


def _sparse_symlog_ticks(ax) -> None:
    """Ticks at 0 and ±10^k for every other decade above SYMLOG_LINEAR, within the axis (every
    decade would crowd it; 1e-2, the band, is always one)."""
    top = max(abs(v) for v in ax.get_ylim())
    k_low = int(np.round(np.log10(SYMLOG_LINEAR))) + 1
    k_low += (k_low - int(np.log10(BAND))) % 2  # the same parity as the band's decade
    decades = [10.0 ** k for k in range(k_low, 10, 2) if 10.0 ** k <= top]
    ax.set_yticks(sorted([0.0] + decades + [-d for d in decades]))


def _finish(fig, axes, shared: bool, ylabel: str, title: str) -> None:
    if shared:
        axes[0].set(xlabel="t (s)", ylabel=ylabel, title=title)
        _legend(axes[0])
        return
    for ax in axes:
        ax.legend(fontsize=7, frameon=False, loc="best")
        ax.tick_params(labelsize=7)
    cols = axes[0].get_gridspec().ncols
    for ax in axes[-cols:]:  # the lowest panel of each column, above a hidden one too
        ax.xaxis.set_tick_params(labelbottom=True)
        ax.set_xlabel("t (s)", fontsize=8)
    fig.supylabel(ylabel, fontsize=9)
    fig.tight_layout()


def scenario_figures(run, out: Path) -> list[str]:
    """Positions vs reference, tracking errors, manifolds (δ/ĥ1, s, σ) and control inputs.

    A joint keeps its colour in every figure (its reference dashed in the same colour); with
    more than :data:`SHARED_AXIS_JOINTS` joints each joint gets its own small panel; s and σ
    are drawn on a symmetric log axis with the ±:data:`BAND` band shaded."""
    out = Path(out)
    tr, sc = run.traj, run.scenario
    m, n = run.model.m, run.model.n
    idx = list(run.ref_idx)
    active = list(run.model.active)
    # the paper's arm keeps Section IV's names (A1_positions.png …); any other model's figures
    # carry its name, so a second model's never overwrite the first's
    prefix = f"{sc.name}_" if run.model.name == "arm3" and run.model.builtin else \
        f"{run.model.name}_{sc.name}_"
    joint = [j["name"] for j in run.model.manifest["joints"]]  # the description's names
    names = []
    title = f"{sc.name}: joint positions ({sc.figures})"
    fig, axes, shared = _joint_axes(m, title)
    for j in range(m):
        # the signal wide and light, its reference dashed on top: both visible when they agree
        axes[j].plot(tr.t, tr.q[:, j], color=_colour(j), lw=2.4, alpha=0.45, label=joint[j])
        if j in idx:
            axes[j].plot(tr.t, tr.q_ref[:, idx.index(j)], "--", lw=0.9, color=_colour(j),
                         label=f"{joint[j]}, reference")
    _finish(fig, axes, shared, "joint position (rad)", title)
    names.append(_save(fig, out / f"{prefix}positions.png"))

    title = f"{sc.name}: tracking errors"
    fig, axes, shared = _joint_axes(len(idx), title)
    for k, j in enumerate(idx):
        err = np.abs(tr.q[:, j] - tr.q_ref[:, k])
        axes[k].semilogy(tr.t, np.maximum(err, LOG_FLOOR), lw=0.8, color=_colour(j),
                         label=f"|e| {joint[j]}")
    _finish(fig, axes, shared, "|q − q_d| (rad, log)", title)
    names.append(_save(fig, out / f"{prefix}errors.png"))

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    if sc.free:
        axes[0].plot(tr.t, tr.state[:, 0], color="k", label="ĥ1")
        axes[0].set(ylabel="ĥ1 (rad/s²)", title=f"{sc.name}: (a) estimate of h1, (b) s1, (c) σ3")
        _legend(axes[0])
        blocks = [(1, tr.block("s1"), "s1", "rad"), (2, tr.block("sigma3"), "σ3", "rad")]
    else:
        delta = tr.block("delta")
        for k in range(delta.shape[1]):
            axes[0].plot(tr.t, delta[:, k], color=_colour(idx[k]), label=f"δ {joint[idx[k]]}")
        axes[0].set(ylabel="δ (rad/s)",
                    title=f"{sc.name}: (a) auxiliary δ, (b) GSMC s, (c) FTSM σ2")
        _legend(axes[0])
        blocks = [(1, tr.block("s"), "s", "rad"), (2, tr.block("sigma"), "σ2", "rad")]
    for row, data, label, unit in blocks:
        ax = axes[row]
        ax.axhspan(-BAND, BAND, color="0.88", lw=0, label=f"±{BAND:g}")
        for k in range(data.shape[1]):
            ax.plot(tr.t, data[:, k], lw=0.8, color=_colour(idx[k]),
                    label=f"{label}, {joint[idx[k]]}")
        ax.set_yscale("symlog", linthresh=SYMLOG_LINEAR)
        _sparse_symlog_ticks(ax)
        ax.set(ylabel=f"{label} ({unit}, symmetric log)")
        _legend(ax)
    axes[-1].set(xlabel="t (s)")
    names.append(_save(fig, out / f"{prefix}manifolds.png"))

    title = f"{sc.name}: control inputs"
    fig, axes, shared = _joint_axes(n, title)
    for k in range(n):
        axes[k].plot(tr.t, tr.u[:, k], lw=0.6, color=_colour(active[k]),
                     label=f"u {joint[active[k]]}")
    _finish(fig, axes, shared, "joint torque (N·m)", title)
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
    ax.set_xlabel(f"{spec['sweep_field']} [{sweep_unit(spec['sweep_field'])}]" if swept
                  else "(no sweep)")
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


def tune_figures(summary: dict, out: Path) -> list[str]:
    """A tune's figures: the optimisation history (each objective per trial; the best so far
    for one objective, the trials of the Pareto front for several: with two objectives no trial
    is "best" in one alone),
    success vs chattering of every trial (Wilson lower bound vs the median total variation of
    u; the Pareto front, the registry's gains and the best marked), and the fANOVA importance
    of each searched gain per objective."""
    out = Path(out)
    trials = summary["trials"]
    number = [r["trial"] for r in trials]
    names = []
    objectives = summary["objectives"]
    fig, axes = plt.subplots(len(objectives), 1, figsize=(7, 2.6 * len(objectives)),
                             squeeze=False, sharex=True)
    on_front = {p["trial"] for p in summary["pareto"]}
    for ax, (i, o) in zip(axes[:, 0], enumerate(objectives), strict=True):
        v = np.array([np.nan if r["values"][i] is None else r["values"][i] for r in trials])
        ax.plot(number, v, ".", color="C0", label="trial")
        if len(objectives) == 1:
            pick = np.fmax.accumulate if o["direction"] == "maximize" else np.fmin.accumulate
            ax.step(number, pick(v), where="post", color="C1", label="best so far")
        else:
            front = [k for k, r in enumerate(trials) if r["trial"] in on_front]
            ax.plot(np.array(number)[front], v[front], "o", mfc="none", color="C1",
                    label="on the Pareto front")
        ax.set_ylabel(o["name"])
        if o["name"] != "success_lower" and np.nanmin(v) > 0:
            ax.set_yscale("log")
        _legend(ax)
    axes[-1, 0].set_xlabel("trial")
    axes[0, 0].set_title(f"{summary['sampler']} on {summary['tune']['campaign']['scenario']}:"
                         " optimisation history (infinite values not drawn)")
    names.append(_save(fig, out / "history.png"))
    fig, ax = plt.subplots(figsize=(7, 3.8))
    tv = np.array([np.nan if r["metrics"]["tv_u_median"] is None else
                   r["metrics"]["tv_u_median"] for r in trials])
    lower = np.array([r["metrics"]["success_lower"] for r in trials])
    ax.plot(tv, lower, ".", color="0.6", label="trial")
    if summary["pareto"]:
        # a line only where the front is of these two objectives; otherwise its points
        pair = {o["name"] for o in objectives} == {"success_lower", "tv_u_median"}
        front = sorted(summary["pareto"], key=lambda p: p["metrics"]["tv_u_median"] or np.inf)
        ax.plot([p["metrics"]["tv_u_median"] for p in front],
                [p["metrics"]["success_lower"] for p in front], "o-" if pair else "o",
                color="C0", ms=4, label="Pareto front" if pair else "Pareto trials")
    for row, style, label in ((summary["default"], "s", "registry gains"),
                              (summary["best"], "*", f"best (trial {summary['best']['trial']})")):
        m = row["metrics"]
        if m is not None and m["tv_u_median"] is not None:
            ax.plot(m["tv_u_median"], m["success_lower"], style, color="C3" if style == "*"
                    else "k", ms=10, label=label)
    if np.any(tv > 0):
        ax.set_xscale("log")
    ax.set_xlabel("total variation of u, median over the runs (N·m)")
    ax.set_ylabel("success rate, Wilson 95 % lower bound")
    ax.set_title("success vs chattering on the tuning draws")
    _legend(ax)
    names.append(_save(fig, out / "pareto.png"))
    imp = {o: v for o, v in summary["importances"].items() if v}
    if imp:
        fig, axes = plt.subplots(1, len(imp), figsize=(3.6 * len(imp), 2.8), squeeze=False)
        for ax, (o, v) in zip(axes[0], imp.items(), strict=True):
            ax.barh(list(v), list(v.values()), color="C0")
            ax.set_xlabel("fANOVA importance")
            ax.set_title(o, fontsize=9)
        names.append(_save(fig, out / "importances.png"))
    return names
