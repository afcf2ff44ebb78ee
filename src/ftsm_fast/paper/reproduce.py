"""``reproduce``: the paper's three runs and the studies beyond them, their figures,
``summary.json`` and the Markdown tables of docs/paper.md."""

from __future__ import annotations

from pathlib import Path

from ftsm_fast.core.outputs import json_text
from ftsm_fast.core.scenarios import SCENARIOS, run_settings
from ftsm_fast.sim.experiments import run_scenario
from ftsm_fast.sim.metrics import BAND, CHATTER_HZ, measure

#: The extra studies of ``reproduce`` beyond the paper's three runs: (label, scenario, kwargs).
STUDIES = {
    "chattering": [(sw, name, {"switching": sw}) for name in ("A1", "A2")
                   for sw in ("sat", "tanh", "implicit")],
    "baselines": [(ctrl, name, {"controller": ctrl}) for name in ("A1", "A2")
                  for ctrl in ("baseline_smc", "baseline_ctc")],
    "plants": [(f"{plant}/{ctrl}", name, {"plant": plant, "controller": ctrl})
               for name in ("A1", "A2")
               for plant, ctrl in (("locked", "step"), ("locked", "step_locked"),
                                   ("paper", "step_locked"))],
}


def reproduce(out_dir, progress=print, duration: float | None = None) -> dict:
    """Run the three scenarios and the studies, write figures and ``summary.json``."""
    from ftsm_fast.sim import plots

    settings = run_settings(duration=duration)  # refused before any run or output
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"settings": dict(settings, band=BAND),
                     "scenarios": {}, **{k: {} for k in STUDIES}}
    main_runs = {}
    total = 3 + sum(len(v) for v in STUDIES.values())
    done = 0
    for name in SCENARIOS:
        done += 1
        progress(f"[{done}/{total}] scenario {name}")
        run = run_scenario(name, duration=duration)
        main_runs[name] = run
        summary["scenarios"][name] = dict(measure(run), settings=run.settings,
                                          figures=plots.scenario_figures(run, out))
    for study, items in STUDIES.items():
        for label, name, kwargs in items:
            done += 1
            progress(f"[{done}/{total}] {study}: {name} {label}")
            run = run_scenario(name, duration=duration, **kwargs)
            summary[study].setdefault(name, {})[label] = measure(run)
            if study == "chattering" and label == "implicit":
                summary[study][name]["figure"] = plots.chattering_figure(
                    main_runs[name], run, out)
    for name in ("A1", "A2"):
        summary["chattering"][name]["sign"] = {
            k: summary["scenarios"][name][k] for k in
            ("t_reach", "rms_error", "max_abs_u", "u_total_variation", "u_rate_rms",
             "u_power_above", "sigma_rms_late")}
        summary["baselines"][name]["step"] = summary["chattering"][name]["sign"]
    (out / "summary.json").write_text(json_text(summary, default=float))
    return summary


def _fmt(x, spec=".3g") -> str:
    if x is None:
        return "—"
    if isinstance(x, list):
        return ", ".join(format(v, spec) for v in x)
    return format(x, spec)


def summary_table(summary: dict) -> str:
    """Markdown tables of a ``reproduce`` summary."""
    lines = ["The paper's own gains (Section IV) in every row of this table; chattering as the"
             " total variation of u over the run (N·m), the RMS of u̇ and the share of u's power"
             f" above {CHATTER_HZ:g} Hz over its second half.", "",
             "| scenario | t_bound (ours / paper) s | t_reach s | RMS error, 2nd half (rad) |"
             " max abs u (N·m) | total variation of u | RMS u̇ (N·m/s) |"
             f" power above {CHATTER_HZ:g} Hz |", "|---|---|---|---|---|---|---|---|"]
    for name, r in summary["scenarios"].items():
        bound = "—" if r["t_bound"] is None else f"{r['t_bound']:.3f} / {r['t_bound_paper']}"
        lines.append(f"| {name} | {bound} | {_fmt(r['t_reach'], '.4f')} | "
                     f"{_fmt(r['rms_error'])} | {_fmt(r['max_abs_u'], '.4g')} | "
                     f"{_fmt(r['u_total_variation'], '.3g')} | {_fmt(r['u_rate_rms'], '.3g')} |"
                     f" {_fmt(r['u_power_above'], '.2f')} |")
    for study, title in (("chattering", "switching"), ("baselines", "controller"),
                         ("plants", "plant/controller")):
        lines += ["", f"| scenario | {title} | t_reach s | RMS error (rad) | max abs u |"
                  f" total variation of u | RMS u̇ | power above {CHATTER_HZ:g} Hz |"
                  " RMS σ, 2nd half |", "|---|---|---|---|---|---|---|---|---|"]
        for name, rows in summary[study].items():
            for label, r in rows.items():
                if not isinstance(r, dict):
                    continue
                lines.append(f"| {name} | {label} | {_fmt(r['t_reach'], '.4f')} | "
                             f"{_fmt(r['rms_error'])} | {_fmt(r['max_abs_u'], '.4g')} | "
                             f"{_fmt(r['u_total_variation'], '.3g')} | "
                             f"{_fmt(r['u_rate_rms'], '.3g')} | "
                             f"{_fmt(r['u_power_above'], '.2f')} | "
                             f"{_fmt(r['sigma_rms_late'], '.2g')} |")
    return "\n".join(lines)
