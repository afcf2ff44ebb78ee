"""The benchmark's figures, written next to its JSON: per-call latency distributions of every
step variant, and ns per call against the number of joints beside Pinocchio."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def latency_figure(latencies: dict[str, np.ndarray], path: Path) -> Path:
    """Empirical CDF of the per-call time of every variant (log x-axis)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for name, lat in sorted(latencies.items(), key=lambda kv: np.median(kv[1])):
        x = np.sort(np.asarray(lat, dtype=float))
        x = np.maximum(x, 1.0)
        y = np.arange(1, len(x) + 1) / len(x)
        keep = np.unique(np.linspace(0, len(x) - 1, min(len(x), 4000)).astype(int))
        ax.semilogx(x[keep], y[keep], lw=1.2, label=f"{name} (median {np.median(x):,.0f} ns)")
    ax.set(xlabel="time per call (ns, log)", ylabel="fraction of calls",
           title="One observer + law-44 step of arm3: per-call time of each variant")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def scaling_figure(res: dict, path: Path) -> Path:
    """ns per call vs m: our B⁻¹, f and step (planar arms, all active) against Pinocchio's aba
    and Minv + nle, and the spatial robots (forward dynamics, B⁻¹, step, Pinocchio's aba)."""
    rows = [r for r in res["scaling"] if not r["passive"]]
    m = [r["m"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for key, label in (("mass_matrix_inv", "ours: B⁻¹"), ("f", "ours: f = −B⁻¹n"),
                       ("step", "ours: step (observer + law 44)")):
        ax.semilogy(m, [r["ns"][key] for r in rows], "o-", label=label)
    for key, label in (("pinocchio_aba_ns", "Pinocchio C++: aba"),
                       ("pinocchio_minv_nle_ns", "Pinocchio C++: Minv + nle")):
        if all(r[key] is not None for r in rows):
            ax.semilogy(m, [r[key] for r in rows], "s--", label=label)
    for name, r in (res.get("robots") or {}).items():
        ax.semilogy([r["dof"]] * 3, [r["ns_forward_dynamics"], r["ns_mass_matrix_inv"],
                                     r["ns_step"]], "k^", ms=5)
        if r["ns_pinocchio_aba"] is not None:
            ax.semilogy([r["dof"]], [r["ns_pinocchio_aba"]], "kv", ms=5)
        ax.annotate(name, (r["dof"], r["ns_step"]), textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
    ax.plot([], [], "k^", label="robots: our fd, B⁻¹, step")
    ax.plot([], [], "kv", label="robots: Pinocchio aba")
    ax.set(xlabel="joints m", ylabel="ns per call (log)",
           title="Compiled cost vs joints: planar arms (lines) and spatial robots (marks)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
