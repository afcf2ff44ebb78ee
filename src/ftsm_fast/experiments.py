"""Runs of the paper's scenarios and what is measured on them (Section IV, and beyond it).

``run_scenario`` simulates one scenario with any controller, plant and switching function;
``measure`` turns a trajectory into the numbers of the summary (convergence time against
Lemma 1's bound, tracking error, control effort and chattering); ``reproduce`` runs the whole set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftsm_fast.gains import GainError, gain_vector, named_gains
from ftsm_fast.loader import Model, load_model
from ftsm_fast.scenarios import (
    DEFAULTS,
    H_A,
    SCENARIOS,
    SWITCHING,
    Scenario,
    initial_manifold,
    lemma1_bound,
    run_settings,
    unknown_scenario,
)
from ftsm_fast.sim import Trajectory, simulate_loop
from ftsm_fast.spec import validate_params

#: σ and δ count as converged once they stay inside ±BAND (rad/s-scaled units of the manifolds).
BAND = 1e-2
LAW44 = ("step", "step_locked", "step_sat", "step_tanh", "step_implicit")
#: Controllers whose observer and reaching law use the discontinuous sign().
SIGN_SWITCHING = ("step", "step_locked", "law31", "baseline_smc", "baseline_ctc")


@dataclass
class Run:
    """One simulation and its settings."""

    scenario: Scenario
    controller: str
    plant: str
    settings: dict
    traj: Trajectory
    model: Model

    @property
    def ref_idx(self) -> list[int]:
        return list(range(self.model.m)) if self.scenario.free else list(self.model.active)


def scenario_gains(model: Model, controller: str, sc: Scenario,
                   overrides: dict | None = None) -> tuple[np.ndarray, dict]:
    """(gain vector, gains by name) of ``controller`` on scenario ``sc``: the registry's
    defaults, then the scenario's overrides, then ``overrides`` (None entries ignored)."""
    entry = model.controllers.get(controller)
    if entry is None:
        raise ValueError(f"unknown controller {controller!r} (known: "
                         f"{', '.join(model.controllers)})")
    if (entry["assumes"] == "free") != sc.free:
        fits = [k for k, v in model.controllers.items() if (v["assumes"] == "free") == sc.free]
        raise ValueError(f"controller {controller!r} ({entry['doc']}) does not apply to scenario"
                         f" {sc.name} ({sc.title}); controllers for it: {', '.join(fits)}")
    values = dict(sc.gains)
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    known = {g["name"] for g in entry["gains"]}
    extra = sorted(set(values) - known - set(sc.gains))
    if extra:
        raise GainError(f"gains {extra} do not apply to controller {controller!r} (its gains:"
                        f" {', '.join(sorted(known))})")
    values = {k: v for k, v in values.items() if k in known}
    return gain_vector(model, controller, values), named_gains(model, controller, values)


def run_scenario(name: str, *, controller: str | None = None, switching: str = "sign",
                 plant: str | None = None, rate: float | None = None,
                 substeps: int | None = None, duration: float | None = None,
                 width: float | None = None, delta_dot_mode: float | None = None,
                 plant_scale: dict[str, float] | None = None, model: str = "arm3") -> Run:
    """Simulate scenario ``name`` ("A1", "A2", "B").

    ``controller`` is a step kernel name (default: law 44's ``step`` family chosen by
    ``switching`` ∈ sign/sat/tanh/implicit for A, ``step_free`` for B); ``plant`` one of
    paper/locked/free (default: the scenario's); ``plant_scale`` multiplies plant parameters by
    flattened name (the controller keeps the nominal ones).
    """
    if name not in SCENARIOS:
        raise unknown_scenario(name)
    sc = SCENARIOS[name]
    if switching not in SWITCHING:
        raise ValueError(f"unknown switching {switching!r} (known: {', '.join(SWITCHING)})")
    ctrl_model = load_model(model)
    controller = controller or ("step_free" if sc.free else SWITCHING[switching])
    plant = plant or sc.plant
    settings = run_settings(rate, substeps, duration)
    scale = dict(plant_scale or {})
    nominal = dict(zip(ctrl_model.param_names, ctrl_model.params.tolist(), strict=True))
    for key, factor in scale.items():
        if key not in nominal:
            raise ValueError(f"plant_scale: unknown parameter {key!r} (known: "
                             f"{', '.join(ctrl_model.param_names)})")
        if isinstance(factor, bool) or not isinstance(factor, int | float) or \
                not math.isfinite(factor):
            raise ValueError(f"plant_scale: factor of {key!r} must be a finite number, got"
                             f" {factor!r}")
    plant_params = np.array(validate_params(
        ctrl_model.param_names, tuple(nominal.values()),
        {k: nominal[k] * f for k, f in scale.items()}, source="plant_scale (scaled value)"))
    gains, named = scenario_gains(ctrl_model, controller, sc, {"width": width,
                                                               "delta_dot_mode": delta_dot_mode})
    n = ctrl_model.n
    if sc.free:
        c0 = np.array([sc.h1_0])
        ref_idx = list(range(ctrl_model.m))
    else:
        qd_a = np.array(sc.qd0)[list(ctrl_model.active)]
        c0 = np.concatenate([qd_a + np.array(sc.delta0), np.zeros(n)])  # z(0) = q̇(0) + δ(0)
        ref_idx = list(ctrl_model.active)
    traj = simulate_loop(ctrl_model, controller, plant, q0=sc.q0, qd0=sc.qd0, c0=c0,
                         ref_idx=ref_idx, ref=np.array(sc.ref, dtype=float).T, tau=sc.tau,
                         gains=gains, plant_params=plant_params, **settings)
    settings.update(controller=controller, plant=plant, gains=named, plant_scale=scale,
                    initial_state={"q": list(sc.q0), "qd": list(sc.qd0),
                                   ("h1_hat" if sc.free else "z"): c0[: (1 if sc.free else n)]
                                   .tolist()}, integrator="RK4, zero-order hold")
    return Run(sc, controller, plant, settings, traj, ctrl_model)


def _settle_time(t: np.ndarray, dev: np.ndarray, band: float) -> float | None:
    """First time after which dev stays ≤ band; None if it is outside at the end."""
    outside = np.nonzero(dev > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def measure(run: Run) -> dict:
    """The summary numbers of one run (see README, "Reproducing Section IV")."""
    tr, m, n = run.traj, run.model.m, run.model.n
    e = tr.q[:, run.ref_idx] - tr.q_ref
    late = tr.t >= tr.t[-1] / 2
    if run.scenario.free:
        sigma = tr.diag[:, 2 * m: 3 * m]
        dev = np.abs(sigma).max(axis=1)
        delta = None
    else:
        sigma, delta = tr.diag[:, 2 * n: 3 * n], tr.diag[:, 3 * n: 4 * n]
        dev = np.maximum(np.abs(sigma).max(axis=1), np.abs(delta).max(axis=1))
    out = {
        "controller": run.controller, "plant": run.plant,
        "t_bound": None, "t_reach": _settle_time(tr.t, dev, BAND),
        "rms_error": np.sqrt((e[late] ** 2).mean(axis=0)).tolist(),
        "max_abs_error_late": np.abs(e[late]).max(axis=0).tolist(),
        "max_abs_u": np.abs(tr.u).max(axis=0).tolist(),
        "u_total_variation": np.abs(np.diff(tr.u, axis=0)).sum(axis=0).tolist(),
        "sigma_rms_late": np.sqrt((sigma[late] ** 2).mean(axis=0)).tolist(),
        "sigma_max_late": float(np.abs(sigma[late]).max()),
        "delta_max_late": None if delta is None else float(np.abs(delta[late]).max()),
        "band": BAND,
        "notes": [],
    }
    g = run.settings["gains"]
    if not run.scenario.free and run.controller in LAW44:
        sigma0, delta0 = initial_manifold(run.scenario, run.model.active, g)
        out["t_bound"] = lemma1_bound(sigma0, delta0, g["eps0"], g["alpha1"])
        out["t_bound_paper"] = run.scenario.paper_t_bound
        out["alpha1_equals_eps1_minus_h"] = math.isclose(g["alpha1"], g["eps1"] - H_A)
    notes = out["notes"]
    if out["t_bound"] is not None and out["t_reach"] is not None:
        verdict = "within" if out["t_reach"] <= out["t_bound"] else "EXCEEDS"
        notes.append(f"measured t_reach {out['t_reach']:.4f} s {verdict} Lemma 1's bound "
                     f"{out['t_bound']:.4f} s")
    if run.controller in SIGN_SWITCHING:
        notes.append(f"sign() sampled at {run.settings['rate']:g} Hz: σ, δ chatter in a band of "
                     f"{max(out['sigma_max_late'], out['delta_max_late'] or 0):.2g} instead of "
                     "reaching 0 (Lemma 1 assumes continuous time)")
    if run.plant == "locked" and run.controller != "step_locked":
        notes.append("locked plant: true active dynamics use B_aa⁻¹, the controller the paper's "
                     "M0 (a block of B⁻¹); the mismatch is a disturbance beyond ε1")
    if run.plant == "paper" and run.controller == "step_locked":
        notes.append("controller models a locked joint (B_aa) but the plant is eqs. 88-91")
    if run.scenario.free:
        notes.append("law 58's (M'M'ᵀ)⁻¹ does not exist (M' is 3×2); with M'⁺ only the part of "
                     "the required acceleration in range(M') is produced: 2 torques cannot "
                     "make 3 manifolds σ3 converge")
    if out["t_reach"] is None:
        notes.append(f"σ/δ never settle inside ±{BAND:g}")
    return out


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
    import json
    from pathlib import Path

    from ftsm_fast import plots

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"settings": dict(DEFAULTS, band=BAND, duration=duration or
                                      DEFAULTS["duration"]),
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
            ("t_reach", "rms_error", "max_abs_u", "u_total_variation", "sigma_rms_late")}
        summary["baselines"][name]["step"] = summary["chattering"][name]["sign"]
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    return summary


def _fmt(x, spec=".3g") -> str:
    if x is None:
        return "—"
    if isinstance(x, list):
        return ", ".join(format(v, spec) for v in x)
    return format(x, spec)


def summary_table(summary: dict) -> str:
    """Markdown tables of a ``reproduce`` summary."""
    lines = ["| scenario | t_bound (ours / paper) s | t_reach s | RMS error, 2nd half (rad) |"
             " max abs u (N·m) | total variation of u |", "|---|---|---|---|---|---|"]
    for name, r in summary["scenarios"].items():
        bound = "—" if r["t_bound"] is None else f"{r['t_bound']:.3f} / {r['t_bound_paper']}"
        lines.append(f"| {name} | {bound} | {_fmt(r['t_reach'], '.4f')} | "
                     f"{_fmt(r['rms_error'])} | {_fmt(r['max_abs_u'], '.4g')} | "
                     f"{_fmt(r['u_total_variation'], '.3g')} |")
    for study, title in (("chattering", "switching"), ("baselines", "controller"),
                         ("plants", "plant/controller")):
        lines += ["", f"| scenario | {title} | t_reach s | RMS error (rad) | max abs u |"
                  " total variation of u | RMS σ, 2nd half |", "|---|---|---|---|---|---|---|"]
        for name, rows in summary[study].items():
            for label, r in rows.items():
                if not isinstance(r, dict):
                    continue
                lines.append(f"| {name} | {label} | {_fmt(r['t_reach'], '.4f')} | "
                             f"{_fmt(r['rms_error'])} | {_fmt(r['max_abs_u'], '.4g')} | "
                             f"{_fmt(r['u_total_variation'], '.3g')} | "
                             f"{_fmt(r['sigma_rms_late'], '.2g')} |")
    return "\n".join(lines)
