"""Checks of the paper's printed control-law formulas (eqs. 43, 44, 50, 58) against the derivation.

Each record has the keys of :func:`codegen.paper.check_paper` and carries its own evidence: a
symbolic residual, or the paper's own numbers recomputed both ways.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from codegen.model import ArmModel


def _eq43() -> dict:
    """Printed σ2 uses |s|^η' sign(s); Section IV's σ2(0) and eq. 45 need ṡ."""
    two_pi = 2 * math.pi
    sd0 = np.array([0.0 - two_pi + 2 * 0.5, 0.0 - two_pi + 2 * 0.0])  # A1: ṡ(0) = q̇ − q̇_d + φ e
    s0 = np.zeros(2)
    printed = s0 + 1.0 * np.abs(s0) ** (5 / 3) * np.sign(s0) + 0.4 * np.abs(s0) * np.sign(s0)
    derived = s0 + 1.0 * np.abs(s0) ** (5 / 3) * np.sign(s0) + 0.4 * np.abs(sd0) * np.sign(sd0)
    return {
        "entry": "eq43", "equation": "43", "verdict": "typo",
        "printed": "σ2 = s + k1|s|^γ' sign(s) + k2|s|^η' sign(s)",
        "derived": "σ2 = s + k1|s|^γ' sign(s) + k2|ṡ|^η' sign(ṡ)",
        "note": (f"with the printed σ2, scenario A1 gives σ2(0) = {printed.round(2).tolist()} since"
                 f" s(0) = 0; Section IV reports [-2.11, -2.51] = k2 ṡ(0) ="
                 f" {derived.round(2).tolist()}, and eq. 45's term k2 η'|·|^(η'-1) s̈ is the"
                 " derivative of k2|ṡ|^η' sign(ṡ)"),
    }


def _eq44() -> dict:
    """The printed k1 term of law 44 lacks a factor ṡ: substitute and show the residual."""
    s, sd = sp.symbols("s sd", positive=True)
    k1, k2, gp, ep = sp.symbols("k1 k2 gamma_p eta_p", positive=True)
    printed_term = -k1 * gp / (ep * k2) * sd ** (1 - ep) * s ** (gp - 1)
    derived_term = -k1 * gp / (ep * k2) * sd ** (1 - ep) * s ** (gp - 1) * sd
    # σ̇2 gains k2 η' |ṡ|^(η'−1) times the difference of the laws' accelerations (eq. 45)
    residual = sp.simplify(k2 * ep * sd ** (ep - 1) * (printed_term - derived_term))
    return {
        "entry": "eq44", "equation": "44", "verdict": "typo",
        "printed": "... - (k1 γ'/(η' k2)) |ṡ|^(1-η') |s|^(γ'-1) ...",
        "derived": "... - (k1 γ'/(η' k2)) |ṡ|^(1-η') |s|^(γ'-1) ṡ ...",
        "note": (f"substituting the printed law into eq. 45 leaves σ̇2 - (reaching law) ="
                 f" {sp.factor(residual)} (for s, ṡ > 0), not 0"),
    }


def _eq50() -> dict:
    """β'' printed as 2α1; the proof (eq. 49) and the paper's numbers use √2 α1."""
    v3, eps0, alpha1 = 6.38, 2.0, 2.9

    def bound(beta: float) -> float:
        a = 2 * eps0
        return 1 / (a * 0.5) * math.log((a * v3**0.5 + beta) / beta)

    return {
        "entry": "eq50", "equation": "50", "verdict": "typo",
        "printed": "β'' = 2 α1",
        "derived": "β'' = √2 α1 (eq. 49 via Lemma 2)",
        "note": ("Section IV uses β'' = 4.10 = √2·2.9 and gets t ="
                 f" {bound(math.sqrt(2) * alpha1):.2f} s; the printed β'' = 2α1 = 5.8 would give"
                 f" {bound(2 * alpha1):.2f} s"),
    }


def _eq58(model: ArmModel) -> dict:
    """M' M'ᵀ is m×m but factors through n < m dimensions: the printed inverse does not exist.

    The evidence printed is the rank (structural, and counted numerically with a tolerance far
    above rounding), never a rounding-level singular value, which would differ between machines.
    """
    values = dict(zip(model.params, model.spec.param_values, strict=True))
    B = sp.lambdify(list(model.q), model.B.subs(values), "numpy")
    rng = np.random.default_rng(1)
    m, n = model.m, len(model.spec.active)
    samples = 50
    ranks = set()
    for _ in range(samples):
        Mp = np.linalg.inv(np.array(B(*rng.uniform(-math.pi, math.pi, m)),
                                    dtype=float))[:, list(model.spec.active)]
        sv = np.linalg.svd(Mp @ Mp.T, compute_uv=False)
        ranks.add(int(np.count_nonzero(sv > 1e-9 * sv[0])))
    numeric = (f"rank {ranks.pop()} at all {samples} random states" if len(ranks) == 1 else
               f"ranks {sorted(ranks)} at {samples} random states")
    return {
        "entry": "eq58", "equation": "58", "verdict": "typo",
        "printed": "u3 = M'ᵀ (M' M'ᵀ)⁻¹ (...)",
        "derived": "u3 = (M'ᵀ M')⁻¹ M'ᵀ (...) = M'⁺ (...)",
        "note": (f"M' is {m}×{n}, so the {m}×{m} matrix M'M'ᵀ has rank ≤ {n} < {m} and no"
                 f" inverse ({numeric}, singular values below 1e-9 of the largest counted as"
                 " zero). The least-squares M'⁺ cancels only the part of the required"
                 " acceleration in range(M'); eq. 62 does not follow"),
    }


def _delta_dot() -> dict:
    return {
        "entry": "eq31/44 δ̇", "equation": "21, 31, 44", "verdict": "unstated",
        "printed": "u contains -D̂ + δ̇",
        "derived": "-D̂ + δ̇ = -D exactly (eq. 21): the law needs D itself",
        "note": ("a sampled controller has no δ̇; we offer δ̇ := 0 (default: D̂ alone, exact once δ"
                 " has converged) and the backward difference of δ (amplifies chattering; see"
                 " 'Values the paper leaves unstated')"),
    }


def check_laws(model: ArmModel) -> list[dict]:
    """Records for the printed control-law formulas."""
    return [_eq43(), _eq44(), _eq50(), _eq58(model), _delta_dot()]
