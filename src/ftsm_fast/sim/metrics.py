"""What is measured on a run (docs/paper.md, "Reproducing Section IV"): convergence time against
Lemma 1's bound, tracking error, control effort and chattering, with notes on what the numbers
mean."""

from __future__ import annotations

import math

import numpy as np

from ftsm_fast.core.outputs import plural
from ftsm_fast.core.scenarios import H_A, initial_manifold, lemma1_bound
from ftsm_fast.sim.experiments import Run

#: σ and δ count as converged once they stay inside ±BAND (units of the manifolds).
BAND = 1e-2
#: Chattering is the torque's power above this frequency (Hz): a joint's drive and structure
#: follow the command up to tens of hertz; what the sampled sign() adds lies at the sample rate.
CHATTER_HZ = 50.0


def chattering(t: np.ndarray, u: np.ndarray) -> dict[str, list[float]]:
    """The measures of chattering a controls reader knows, per column of ``u`` (N, n) sampled
    at the instants ``t``: ``u_rate_rms`` the RMS of u̇ (N·m/s, by differences of the held
    samples) and ``u_power_above`` the share of u's power (its mean removed) above
    :data:`CHATTER_HZ` (0: smooth; near 1: the command is mostly switching)."""
    if len(t) < 3:
        return {"u_rate_rms": [None] * u.shape[1], "u_power_above": [None] * u.shape[1]}
    dt = float(np.median(np.diff(t)))
    rate = np.sqrt(np.mean((np.diff(u, axis=0) / dt) ** 2, axis=0))
    power = np.abs(np.fft.rfft(u - u.mean(axis=0), axis=0)) ** 2
    f = np.fft.rfftfreq(len(u), dt)
    total = power.sum(axis=0)
    share = np.where(total > 0, power[f > CHATTER_HZ].sum(axis=0) / np.where(total > 0, total,
                                                                             1.0), 0.0)
    return {"u_rate_rms": rate.tolist(), "u_power_above": share.tolist()}


def _settle_time(t: np.ndarray, dev: np.ndarray, band: float) -> float | None:
    """First time after which dev stays ≤ band; None if it is outside at the end."""
    outside = np.nonzero(dev > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def measure(run: Run) -> dict:
    """The summary numbers of one run (see docs/paper.md, "Reproducing Section IV")."""
    tr, m, n = run.traj, run.model.m, run.model.n
    ctrl = run.model.controllers[run.controller]
    e = tr.q[:, run.ref_idx] - tr.q_ref
    late = tr.t >= tr.t[-1] / 2
    if run.scenario.free:
        sigma = tr.block("sigma3")
        dev = np.abs(sigma).max(axis=1)
        delta = None
    else:
        sigma, delta = tr.block("sigma"), tr.block("delta")
        dev = np.maximum(np.abs(sigma).max(axis=1), np.abs(delta).max(axis=1))
    out = {
        "controller": run.controller, "plant": run.plant,
        "t_bound": None, "t_reach": _settle_time(tr.t, dev, BAND),
        "rms_error": np.sqrt((e[late] ** 2).mean(axis=0)).tolist(),
        "max_abs_error_late": np.abs(e[late]).max(axis=0).tolist(),
        "max_abs_u": np.abs(tr.u).max(axis=0).tolist(),
        "u_total_variation": np.abs(np.diff(tr.u, axis=0)).sum(axis=0).tolist(),
        **chattering(tr.t[late], tr.u[late]),  # (the second half: after the reaching phase)
        "chatter_hz": CHATTER_HZ,
        "sigma_rms_late": np.sqrt((sigma[late] ** 2).mean(axis=0)).tolist(),
        "sigma_max_late": float(np.abs(sigma[late]).max()),
        "delta_max_late": None if delta is None else float(np.abs(delta[late]).max()),
        "band": BAND,
        "notes": [],
    }
    g = run.settings["gains"]
    if ctrl.law == "44":
        sigma0, delta0 = initial_manifold(run.scenario, run.model.active, g)
        out["t_bound"] = lemma1_bound(sigma0, delta0, g["eps0"], g["alpha1"])
        out["t_bound_paper"] = run.scenario.paper_t_bound
        out["alpha1_equals_eps1_minus_h"] = math.isclose(g["alpha1"], g["eps1"] - H_A)
    notes = out["notes"]
    if out["t_bound"] is not None and out["t_reach"] is not None:
        verdict = "within" if out["t_reach"] <= out["t_bound"] else "EXCEEDS"
        notes.append(f"measured t_reach {out['t_reach']:.4f} s {verdict} Lemma 1's bound "
                     f"{out['t_bound']:.4f} s")
    if ctrl.switching == "sign" and not run.scenario.free:
        notes.append(f"sign() sampled at {run.settings['rate']:g} Hz: σ, δ chatter in a band of "
                     f"{max(out['sigma_max_late'], out['delta_max_late'] or 0):.2g} instead of "
                     "reaching 0 (Lemma 1 assumes continuous time)")
    if run.plant == "locked" and ctrl.assumes == "paper":
        notes.append("locked plant: true active dynamics use B_aa⁻¹, the controller the paper's "
                     "M0 (a block of B⁻¹); the mismatch is a disturbance beyond ε1")
    if run.plant == "paper" and ctrl.assumes == "locked":
        notes.append("controller models a locked joint (B_aa) but the plant is eqs. 88-91")
    if run.scenario.free:
        notes.append(f"law 58's (M'M'ᵀ)⁻¹ does not exist (M' is {m}×{n}); with M'⁺ only the part"
                     " of the required acceleration in range(M') is produced: "
                     f"{plural(n, 'torque')} cannot make {plural(m, 'manifold')} σ3 converge")
    if out["t_reach"] is None:
        notes.append(f"σ/δ never settle inside ±{BAND:g}")
    ref = run.scenario.samples
    if ref is not None and (ref[0, 0] > tr.t[0] or ref[-1, 0] < tr.t[-1]):
        notes.append(f"the reference covers {ref[0, 0]:g}–{ref[-1, 0]:g} s of the run's"
                     f" {tr.t[0]:g}–{tr.t[-1]:g} s: outside it q_d is held at rest")
    return out
