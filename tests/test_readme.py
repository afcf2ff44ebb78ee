"""The README says what the code does: its tables are the commands' outputs (from committed files
and registry data only, so no machine's rounding enters), every Python block runs, every command
it shows parses, and its test command is the one .ci/run runs."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def test_readme_errata_table_is_the_commands_output():
    table = subprocess.run([sys.executable, "-m", "codegen", "check-paper"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.strip()
    assert table in README


def test_readme_section_iv_tables_are_the_committed_summary():
    from ftsm_fast.reproduce import summary_table

    summary = json.loads((REPO / "docs" / "figures" / "summary.json").read_text())
    assert summary_table(summary) in README


def test_readme_benchmark_tables_are_the_committed_results():
    tables = (REPO / "docs" / "benchmarks.md").read_text().strip()
    assert tables in README


def test_readme_gain_tables_are_the_registry():
    from ftsm_fast import load_model
    from ftsm_fast.gains import gain_table

    arm = load_model("arm3")
    for kernel in ("step", "step_free"):
        assert gain_table(arm, kernel) in README, kernel


@pytest.mark.parametrize("index", range(len(blocks("python"))))
def test_readme_python_block_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks("python")[index], f"README python block {index + 1}", "exec"), {})


def commands() -> list[str]:
    """Every `python -m …` the README shows, in code blocks and in inline code."""
    found = []
    for block in blocks("bash"):
        for line in block.splitlines():
            for part in line.split("#")[0].split("&&"):
                if part.strip().startswith("python -m"):
                    found.append(part.strip())
    found += [c for c in re.findall(r"`(python -m [^`]+)`", README)]
    # usage lines (placeholders such as DIR or [--out ROOT]) are syntax, not commands
    placeholder = re.compile(r"\b[A-Z]{3,}\b|\[|\||…")
    return sorted({c for c in found if not placeholder.search(c)})


PARSERS = {"ftsm_fast": "ftsm_fast.__main__", "codegen": "codegen.__main__",
           "benchmarks": "benchmarks.__main__"}


@pytest.mark.parametrize("command", commands())
def test_readme_command_parses(command, tmp_path, monkeypatch):
    import importlib

    words = shlex.split(command)
    words = words[:words.index(">")] if ">" in words else words
    module = words[2]
    if module == "pytest":
        return  # the test command itself: test_ci_runs_the_readme_test_command
    monkeypatch.chdir(tmp_path)  # --out folders are created (and checked) at parse time
    importlib.import_module(PARSERS[module]).build_parser().parse_args(words[3:])


def test_readme_files_and_folders_it_names_exist():
    for path in re.findall(r"`((?:src|codegen|generated|examples|benchmarks|tests|docs)/[^`* ]+)`",
                           README):
        if "<" in path or "{" in path:
            continue
        assert (REPO / path).exists(), path


def test_ci_runs_the_readme_test_command():
    readme = README.splitlines()
    cmd = next(line.strip() for line in readme if line.strip().startswith("python -m pytest"))
    assert cmd in (REPO / ".ci" / "run").read_text()


def inline_calls() -> list[str]:
    """Inline code of the README that calls our API (placeholders such as <name> excepted)."""
    spans = re.findall(r"`((?:arm|ftsm_fast|gain_vector)[\w.]*\([^`]*\))`", README)
    return sorted({s for s in spans if "<" not in s})


@pytest.mark.parametrize("call", inline_calls())
def test_readme_inline_call_runs(call):
    import numpy as np

    import ftsm_fast
    from ftsm_fast.gains import gain_vector

    arm = ftsm_fast.load_model("arm3", backend="casadi" if "casadi" in call else "numba")
    eval(call, {"arm": arm, "ftsm_fast": ftsm_fast, "gain_vector": gain_vector, "np": np,
                "name": "step", "params": arm.params})


def _campaigns() -> list[Path]:
    return sorted(p.parent for p in (REPO / "docs" / "campaigns").glob("*/summary.json"))


def test_readme_campaign_tables_are_the_committed_summaries():
    from ftsm_fast.campaign import summary_markdown

    assert _campaigns()
    for folder in _campaigns():
        summary = json.loads((folder / "summary.json").read_text())
        table = summary_markdown(summary)
        assert (folder / "summary.md").read_text().strip() == table, folder.name
        assert table in README, folder.name


@pytest.mark.parametrize("folder", _campaigns(), ids=lambda p: p.name)
def test_committed_campaign_results_come_from_the_example_spec(folder):
    """Every field the example spec gives is what the committed campaign ran (the model's own
    checks need its build, which a user's robot has only after its build command)."""
    import tomllib

    spec = tomllib.loads((REPO / "examples" / "campaigns" / f"{folder.name}.toml").read_text())
    ran = json.loads((folder / "spec.json").read_text())
    sweep = spec.pop("sweep", None)
    assert ran["sweep_field"] == (sweep["field"] if sweep else None)
    if sweep:
        assert ran["levels"] == [float(v) for v in sweep["levels"]]
    for key, value in spec.items():
        if isinstance(value, dict) and key in ("uncertainty", "realism", "gains", "track"):
            for k, v in value.items():
                assert ran[key][k] == v, (folder.name, key, k)
        elif key == "controllers":
            assert ran[key] == value
        else:
            assert ran[key] == value, (folder.name, key)
