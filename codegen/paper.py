"""The paper's printed 3-link model (eqs. 69–90) as data, and its check against the derivation.

Each entry is transcribed twice: ``raw`` is the OCR text read literally, ``repaired`` undoes the
evident OCR slips listed in ``repairs``. Verdicts: ``match`` (raw equals the derivation), ``ocr``
(equal after the named repairs) or ``typo`` (the printed formula itself is wrong). Comparison is
symbolic, for general parameters: both sides are expanded over sin/cos of single joint angles and
reduced modulo sin² + cos² = 1, a canonical form for these trigonometric polynomials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from codegen.model import ArmModel, derive
from ftsm_fast.describe.descriptions import load_spec


@dataclass(frozen=True)
class Printed:
    """One printed entry: literal OCR reading, repaired reading, and the repairs made."""

    entry: str
    equation: str
    raw: str
    repaired: str
    repairs: tuple[str, ...] = ()


# fmt: off
PRINTED: tuple[Printed, ...] = (
    Printed("b11", "70",
            "I_l1 + m_l1*l1**2 + k_r1**2*I_m1 + I_l2 + m_m2*a1**2 + I_m2 + I_l3 + I_m3"
            " + m_l2*(a1**2 + l2**2 + 2*a1*l2*c2) + m_m3*(a1**2 + a2**2 + 2*a1*a2*c1)"
            " + m_l3*(a1**2 + a2**2 + l3**2 + 2*a1*a2*c2 + 2*a1*l3*c2*3 + 2*a2*l3*c3)",
            "I_l1 + m_l1*l1**2 + k_r1**2*I_m1 + I_l2 + m_m2*a1**2 + I_m2 + I_l3 + I_m3"
            " + m_l2*(a1**2 + l2**2 + 2*a1*l2*c2) + m_m3*(a1**2 + a2**2 + 2*a1*a2*c1)"
            " + m_l3*(a1**2 + a2**2 + l3**2 + 2*a1*a2*c2 + 2*a1*l3*c23 + 2*a2*l3*c3)",
            ("'c_2 3' is c23 (subscript split by OCR)",)),
    Printed("b22", "71",
            "I_l2 + I_l3 + k_r2**2*I_m2 + I_m3 + m_m3*a2**2 + m_l2*I2**2"
            " + m_l3*(a2**2 + l3**2 + 2*a2*l3*c3)",
            "I_l2 + I_l3 + k_r2**2*I_m2 + I_m3 + m_m3*a2**2 + m_l2*l2**2"
            " + m_l3*(a2**2 + l3**2 + 2*a2*l3*c3)",
            ("'I_2^2' is l2^2 (letter l read as I)",)),
    Printed("b33", "72", "I_l3 + k_r3**2*I_m3 + m_l3*l3**2", "I_l3 + k_r3**2*I_m3 + m_l3*l3**2"),
    Printed("b12", "73",
            "I_l2 + I_l3 + k_r2*I_m2 + I_m3 + m_m3*(a2**2 + a1*a2*c2) + m_l2*(l2**2 + a1*l2*c2)"
            " + m_l3*(a2**2 + l3**2 + a1*a2*c2 + a1*l3*c23 + 2*a2*l3*c3)",
            "I_l2 + I_l3 + k_r2*I_m2 + I_m3 + m_m3*(a2**2 + a1*a2*c2) + m_l2*(l2**2 + a1*l2*c2)"
            " + m_l3*(a2**2 + l3**2 + a1*a2*c2 + a1*l3*c23 + 2*a2*l3*c3)"),
    Printed("b13", "74", "I_l3 + k_r3*I_m3 + m_l3*(l3**2 + a1*l3*c23 + a2*l3*c3)",
            "I_l3 + k_r3*I_m3 + m_l3*(l3**2 + a1*l3*c23 + a2*l3*c3)"),
    Printed("b23", "75", "I_l3 + k_r3*I_m3 + m_l3*(l3**2 + a2*l3*c3)",
            "I_l3 + k_r3*I_m3 + m_l3*(l3**2 + a2*l3*c3)"),
    Printed("h11", "76",
            "-m_m3*a1*a2*s1*qd1 - (m_l3*a1*l3*s2*s3 + m_l3*a2*l3*s3)*qd3"
            " - (m_l2 + m_l3*a1*a2*s2 + a1*l2*s2 + m_l3*a1*l3*s2*s3)*qd2",
            "-m_m3*a1*a2*s1*qd1 - (m_l3*a1*l3*s23 + m_l3*a2*l3*s3)*qd3"
            " - (m_l2*a1*l2*s2 + m_l3*a1*a2*s2 + m_l3*a1*l3*s23)*qd2",
            ("'s_2 s_3' is s23 (subscript split by OCR)",
             "'m_l2 + … + a1 l2 s2' is m_l2 a1 l2 s2 (a stray '+': a mass cannot be added to"
             " mass·length²)")),
    Printed("h22", "77", "-(m_l3*a2*l3*s3)*qd3", "-(m_l3*a2*l3*s3)*qd3"),
    Printed("h33", "78", "-(m_l3*a1*a2*s2)*qd2 - (m_l3*a2*l3*s3)*qd3",
            "-(m_l3*a1*a2*s2)*qd2 - (m_l3*a2*l3*s3)*qd3"),
    Printed("h12", "79",
            "-(m_l2*a1*l2*s2 + m_l3*a1*l3*s2*s3 + m_l3*a1*a2*s2)*qd1"
            " - (m_l3*a1*a2*s2 + m_l3*a1*l3*s2*s3 + m_m3*a1*a2*s2 + m_l2*a1*l2*s2)*qd2"
            " - (m_l3*a2*l3*s3 + m_l3*a1*l3*s2*s3)*qd3",
            "-(m_l2*a1*l2*s2 + m_l3*a1*l3*s23 + m_l3*a1*a2*s2)*qd1"
            " - (m_l3*a1*a2*s2 + m_l3*a1*l3*s23 + m_m3*a1*a2*s2 + m_l2*a1*l2*s2)*qd2"
            " - (m_l3*a2*l3*s3 + m_l3*a1*l3*s23)*qd3",
            ("'s_2 s_3' is s23 (subscript split by OCR)",)),
    Printed("h13", "80",
            "-(m_l3*a1*l3*s2*s3 + m_l3*a2*l3*s3)*qd1 - (m_l3*a1*l3*s2*s3 + m_l3*a2*l3*s3)*qd2"
            " - (m_l3*a2*l3*s2 + m_l3*a1*l3*s2*s)*qd3",
            "-(m_l3*a1*l3*s23 + m_l3*a2*l3*s3)*qd1 - (m_l3*a1*l3*s23 + m_l3*a2*l3*s3)*qd2"
            " - (m_l3*a2*l3*s2 + m_l3*a1*l3*s23)*qd3",
            ("'s_2 s_3' is s23 (subscript split by OCR)",
             "'s_2 s' is s23 (subscript truncated by OCR)")),
    Printed("h21", "81",
            "(m_l2*a1*l2*s2 + m_l3*a1*a2*s2 + m_l3*a1*l3*s2*s3)*qd1 - (m_l3*a2*l3*s3)*qd3",
            "(m_l2*a1*l2*s2 + m_l3*a1*a2*s2 + m_l3*a1*l3*s23)*qd1 - (m_l3*a2*l3*s3)*qd3",
            ("'s_2 s_3' is s23 (subscript split by OCR)",)),
    Printed("h23", "82", "-(m_l3*a2*l3*s3)*qd1 - (m_l3*a2*l3*s3)*qd2 - (m_l3*a2*l3*s3)*qd3",
            "-(m_l3*a2*l3*s3)*qd1 - (m_l3*a2*l3*s3)*qd2 - (m_l3*a2*l3*s3)*qd3"),
    Printed("h31", "83", "(m_l3*a1*l3*s23 + m_l3*a2*l3*s3)*qd1 + (m_l3*a2*l3*s3)*qd2",
            "(m_l3*a1*l3*s23 + m_l3*a2*l3*s3)*qd1 + (m_l3*a2*l3*s3)*qd2"),
    Printed("h32", "84", "(m_l3*a2*l3*s3)*qd1 + (m_l3*a2*l3*s3)*qd2 - (m_l3*a2*l3*s3)*qd3",
            "(m_l3*a2*l3*s3)*qd1 + (m_l3*a2*l3*s3)*qd2 - (m_l3*a2*l3*s3)*qd3"),
    Printed("g1", "85",
            "(m_l2*l2 + m_m3*a2 + m_l3*a2)*g*c12 + m_l3*l3*g*c123"
            " + (m_l1*l1 + m_l2*a1 + m_l3*a1 + m_l4*a1 + m_l5*a1 + m_l6*a1)"
            " + (m_l1*I1 + m_l3*a1 + m_l2*a1 + m_m2*a1 + m_m3*a1)*g*c1",
            "(m_l2*l2 + m_m3*a2 + m_l3*a2)*g*c12 + m_l3*l3*g*c123"
            " + (m_l1*l1 + m_l3*a1 + m_l2*a1 + m_m2*a1 + m_m3*a1)*g*c1",
            ("the line '(m_l1 l1 + m_l2 a1 + m_l3 a1 + m_l4 a1 + m_l5 a1 + m_l6 a1)' is a garbled"
             " duplicate of the next one (a 3-link arm has no m_l4..m_l6) and is dropped",
             "'I_1' is l1 (letter l read as I)")),
    Printed("g2", "86", "(m_l2*l2 + m_l3*a2 + m_m3*a2)*g_c12 + m_l3*l3*g_c123",
            "(m_l2*l2 + m_l3*a2 + m_m3*a2)*g*c12 + m_l3*l3*g*c123",
            ("'g_c12', 'g_c123' are g·c12, g·c123 (spacing lost)",)),
    Printed("g3", "87", "m_l3*l3*g*c123", "m_l3*l3*g*c123"),
)
# fmt: on


def _namespace(model: ArmModel) -> dict[str, sp.Expr]:
    """Names used by the printed text: parameters, q̇, and c_ij…/s_ij… of sums of joint angles."""
    ns: dict[str, sp.Expr] = {str(p): p for p in model.params}
    ns["g"] = model.p("g0")
    q = model.q
    for i in range(model.m):
        ns[f"qd{i + 1}"] = model.qd[i]
    for start in range(model.m):
        for stop in range(start + 1, model.m + 1):
            idx = "".join(str(k + 1) for k in range(start, stop))
            ns[f"c{idx}"] = sp.cos(sum(q[start:stop]))
            ns[f"s{idx}"] = sp.sin(sum(q[start:stop]))
    return ns


def parse(text: str, model: ArmModel) -> sp.Expr:
    """Parse a transcription; names outside the namespace become stray symbols (and mismatch)."""
    return sp.expand(sp.sympify(text, locals=_namespace(model)))


def canonical(expr: sp.Expr, q: sp.Matrix) -> sp.Expr:
    """Canonical form: polynomial in sin q_i, cos q_i with every cos² replaced by 1 − sin²."""
    e = sp.expand(sp.expand_trig(expr))
    S = [sp.Symbol(f"_S{i}") for i in range(len(q))]
    Cs = [sp.Symbol(f"_C{i}") for i in range(len(q))]
    e = e.subs({sp.sin(qi): s for qi, s in zip(q, S, strict=True)})
    e = e.subs({sp.cos(qi): c for qi, c in zip(q, Cs, strict=True)})
    poly = sp.Poly(e, *Cs)
    out = sp.Integer(0)
    for (*powers,), coeff in poly.terms():
        term = coeff
        for c, s, k in zip(Cs, S, powers, strict=True):
            term *= (1 - s**2) ** (k // 2) * c ** (k % 2)
        out += term
    return sp.expand(out)


def equal(a: sp.Expr, b: sp.Expr, q: sp.Matrix) -> bool:
    """Symbolic equality for general parameters and angles."""
    return canonical(a - b, q) == 0


def _term_diff(printed: sp.Expr, derived: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """(printed terms that are wrong, correct terms missing) at the level of printed atoms."""
    p = sp.Add.make_args(sp.expand(printed))
    d = sp.Add.make_args(sp.expand(derived))
    wrong = sp.Add(*[t for t in p if t not in d])
    missing = sp.Add(*[t for t in d if t not in p])
    return wrong, missing


def derived_entry(model: ArmModel, entry: str) -> sp.Expr:
    """The derived counterpart of a printed entry name: b_ij → B, h_ij → C, g_i → g (g0 = g)."""
    kind, idx = entry[0], entry[1:]
    if kind == "g":
        return model.g[int(idx) - 1]
    i, j = int(idx[0]) - 1, int(idx[1]) - 1
    return (model.B if kind == "b" else model.C)[i, j]


def _numeric_size(model: ArmModel, expr: sp.Expr, ref: sp.Expr, rng: np.random.Generator) -> tuple:
    """max |expr| and max |ref| over random states at the paper's parameter values."""
    values = dict(zip(model.params, model.spec.param_values, strict=True))
    syms = list(model.q) + list(model.qd)
    f = sp.lambdify(syms, expr.subs(values), "numpy")
    r = sp.lambdify(syms, ref.subs(values), "numpy")
    qs = rng.uniform(-math.pi, math.pi, (2000, model.m))
    qds = rng.uniform(-2 * math.pi, 2 * math.pi, (2000, model.m))
    args = [*qs.T, *qds.T]
    return float(np.max(np.abs(np.broadcast_to(f(*args), (2000,))))), float(
        np.max(np.abs(np.broadcast_to(r(*args), (2000,))))
    )


def check_paper(model: ArmModel | None = None) -> list[dict]:
    """Compare every printed b/h/g entry with the derivation; return one record per entry.

    Records have keys ``entry``, ``verdict``, ``printed``, ``derived``, ``note`` (plus
    ``max_abs_error`` and ``max_abs_derived`` at the paper's parameters for typos), followed by
    three summary records: ``Cqd`` (printed C q̇ vs derived), ``Cqd|qd3=0`` and ``D90`` (eq. 90).
    """
    model = model or derive(load_spec("arm3"))
    rng = np.random.default_rng(0)
    records = []
    printed_C = sp.zeros(3, 3)
    for item in PRINTED:
        derived = derived_entry(model, item.entry)
        raw = parse(item.raw, model)
        repaired = parse(item.repaired, model)
        if item.entry[0] == "h":
            printed_C[int(item.entry[1]) - 1, int(item.entry[2]) - 1] = repaired
        note = "; ".join(item.repairs)
        record = {"entry": item.entry, "equation": item.equation, "printed": str(repaired),
                  "derived": str(sp.factor_terms(derived))}
        if equal(raw, derived, model.q):
            record.update(verdict="match", note="")
        elif equal(repaired, derived, model.q):
            record.update(verdict="ocr", note=note)
        else:
            wrong, missing = _term_diff(repaired, derived)
            err, ref = _numeric_size(model, repaired - derived, derived, rng)
            text = f"wrong printed terms: {wrong}; correct terms: {missing}"
            record.update(verdict="typo", note=f"{note}; {text}" if note else text,
                          max_abs_error=err, max_abs_derived=ref)
        records.append(record)

    qd = model.qd
    for label, subs in (("Cqd", {}), ("Cqd_locked", {qd[2]: 0})):
        diff = ((printed_C - model.C) * qd).subs(subs)
        ok = all(equal(d, 0, model.q) for d in diff)
        err = max(_numeric_size(model, d, d, rng)[0] for d in diff)
        records.append({
            "entry": label, "equation": "76-84",
            "verdict": "match" if ok else "typo",
            "printed": "printed C(q,q̇)q̇" + (" with q̇3 = 0" if subs else ""),
            "derived": "Christoffel C(q,q̇)q̇" + (" with q̇3 = 0" if subs else ""),
            "note": ("the printed C gives the same vector C q̇" if ok else
                     f"the printed C does not reproduce C q̇: max |error| {err:.3g} N·m at the"
                     " paper's parameters, |q| ≤ π, |q̇| ≤ 2π"),
            "max_abs_error": err,
        })
    records.append(_check_eq90(model, rng))
    return records


def _check_eq90(model: ArmModel, rng: np.random.Generator) -> dict:
    """Eq. 90's friction uses sign(q_i); moving eq. 69's terms to the right gives sgn(q̇_i)."""
    fs = model.p("f_s")
    q, qd = model.q, model.qd
    printed = sp.Matrix([fs * sp.sign(q[i]) for i in range(3)])
    from69 = sp.Matrix([fs * sp.sign(qd[0]), fs * sp.sign(qd[1]), 0])  # q̇3 = 0 (locked)
    values = dict(zip(model.params, model.spec.param_values, strict=True))
    Bf = sp.lambdify(list(q), model.B.subs(values), "numpy")
    gap_f = sp.lambdify(list(q) + list(qd), (printed - from69).subs(values), "numpy")
    worst = 0.0
    for _ in range(500):
        qv = rng.uniform(-math.pi, math.pi, 3)
        qdv = np.append(rng.uniform(-2 * math.pi, 2 * math.pi, 2), 0.0)
        gap = np.asarray(gap_f(*qv, *qdv), dtype=float).ravel()
        worst = max(worst, float(np.linalg.norm(np.linalg.solve(Bf(*qv), gap))))
    return {
        "entry": "D90", "equation": "90", "verdict": "typo",
        "printed": "D = -B^-1 (f_s sign(q) + f_d [q̇1, q̇2, 0] + τ1 [1,1,1])",
        "derived": "D = -B^-1 (f_s sgn(q̇) + f_d q̇ + τ1 [1,1,1]) from eq. 69, q̇3 = 0",
        "note": ("static friction is printed as f_s sign(q_i); eq. 69 has f_s sgn(q̇_i), and with"
                 " q̇3 = 0 its third entry vanishes. Effect at the paper's f_s: max ‖ΔD‖ ="
                 f" {worst:.3g} rad/s² over random states"),
        "max_abs_error": worst,
    }


def errata_table(records: list[dict]) -> str:
    """Markdown table of the records (the errata table of docs/paper.md)."""
    lines = ["| entry | eq. | verdict | note |", "|---|---|---|---|"]
    for r in records:
        size = ""
        if r["verdict"] == "typo" and "max_abs_derived" in r:
            size = (f" (max error {r['max_abs_error']:.3g} vs max |entry|"
                    f" {r['max_abs_derived']:.3g})")
        note = (r["note"] + size).replace("|", "\\|").replace("**", "^").replace("*", "·")
        lines.append(f"| {r['entry']} | {r['equation']} | {r['verdict']} | {note} |")
    return "\n".join(lines)
