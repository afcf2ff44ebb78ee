"""`python -m codegen check-paper` finds the paper's printed errors.

Expected verdicts come from a hand derivation of the 3-link arm (Siciliano §7.2), written down
before the tool ran: e.g. b11 must contain 2 a1 a2 m_m3 cos q2 (the printed cos q1 is wrong), and
h33 = 0 because b33 is constant, so the printed h33 ≠ 0 is wrong.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from codegen.paper import PRINTED, check_paper

EXPECTED = {
    "b11": "typo", "b22": "ocr", "b33": "match", "b12": "match", "b13": "match", "b23": "match",
    "h11": "typo", "h22": "match", "h33": "typo", "h12": "typo", "h13": "typo", "h21": "typo",
    "h23": "match", "h31": "match", "h32": "typo", "g1": "ocr", "g2": "ocr", "g3": "match",
    "Cqd": "typo", "Cqd_locked": "typo", "D90": "typo",
}
LAW_EXPECTED = {"eq43": "typo", "eq44": "typo", "eq50": "typo", "eq58": "typo",
                "eq31/44 δ̇": "unstated"}


@pytest.fixture(scope="module")
def records(arm3_symbolic):
    return {r["entry"]: r for r in check_paper(arm3_symbolic)}


def test_every_printed_entry_is_judged(records):
    assert {p.entry for p in PRINTED} | {"Cqd", "Cqd_locked", "D90"} == set(records)


@pytest.mark.parametrize("entry", sorted(EXPECTED))
def test_verdict(records, entry):
    assert records[entry]["verdict"] == EXPECTED[entry], records[entry]["note"]


def test_typo_notes_name_the_wrong_and_the_correct_term(records):
    assert "cos(q1)" in records["b11"]["note"] and "cos(q2)" in records["b11"]["note"]
    assert "qd1*sin(q1)" in records["h11"]["note"]      # printed −m_m3 a1 a2 s1 q̇1
    assert "qd2*sin(q2)" in records["h11"]["note"]      # should be −m_m3 a1 a2 s2 q̇2
    assert "sign(q_i)" in records["D90"]["note"]


def test_errors_are_sized_at_the_papers_parameters(records):
    # b11's wrong term is 2 a1 a2 m_m3 (cos q1 − cos q2): at most 4 kg m² at the paper's values
    assert 3.0 < records["b11"]["max_abs_error"] <= 4.0 + 1e-9
    assert records["D90"]["max_abs_error"] < 1e-2  # f_s = 0.001: numerically tiny


def test_cli_json_shape():
    out = subprocess.run([sys.executable, "-m", "codegen", "check-paper", "--json"],
                         capture_output=True, text=True, check=True).stdout
    rows = json.loads(out)
    assert all(set(r) == {"entry", "verdict", "printed", "derived", "note"} for r in rows)
    assert {r["entry"]: r["verdict"] for r in rows} == EXPECTED | LAW_EXPECTED


def test_law_errata_carry_their_evidence(arm3_symbolic):
    from codegen.paper_laws import check_laws

    records = {r["entry"]: r for r in check_laws(arm3_symbolic)}
    assert "[-2.11, -2.51]" in records["eq43"]["note"] and "[0.0, 0.0]" in records["eq43"]["note"]
    assert "not 0" in records["eq44"]["note"] and "(sd - 1)" in records["eq44"]["note"]
    assert "t = 0.62 s" in records["eq50"]["note"]
    assert "rank ≤ 2 < 3" in records["eq58"]["note"]
    assert "rank 2 at all 50 random states" in records["eq58"]["note"]


class _Jittered:
    """A NumPy generator whose uniform draws are perturbed by a relative 1e-11: what another
    CPU's libm, SIMD path or BLAS does to a computation, only larger."""

    _default_rng = staticmethod(np.random.default_rng)

    def __init__(self, seed):
        self._rng = self._default_rng(seed)
        self._noise = self._default_rng(987)

    def uniform(self, low=0.0, high=1.0, size=None):
        x = self._rng.uniform(low, high, size)
        return x * (1.0 + 1e-11 * self._noise.standard_normal(np.shape(x)))


def test_errata_table_holds_no_rounding_level_number(arm3_symbolic, monkeypatch):
    """docs/paper.md holds this table as text, so no printed number may depend on rounding."""
    from codegen.paper import errata_table
    from codegen.paper_laws import check_laws

    def table():
        return errata_table(check_paper(arm3_symbolic) + check_laws(arm3_symbolic))

    exact = table()
    monkeypatch.setattr(np.random, "default_rng", _Jittered)
    assert table() == exact
