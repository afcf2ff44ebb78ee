"""The README and the documentation site say what the code does: their tables are the commands'
outputs (from committed files and registry data only, so no machine's rounding enters), every
Python block runs, every command they show parses, every file they name exists, the site builds
with warnings as errors, the README fits one screen's worth of steps (≤ 12 KB), and its test
command is the one .ci/run runs."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text()
DOCS = REPO / "docs"
#: the pages: the README and the site's Markdown pages (not the command outputs they include)
PAGES = {"README.md": README} | {
    f"docs/{p.name}": p.read_text() for p in sorted(DOCS.glob("*.md")) if p.name != "benchmarks.md"}
ALL = "\n".join(PAGES.values())


def page(name: str) -> str:
    return PAGES[f"docs/{name}.md"]


def blocks(language: str) -> list[tuple[str, str]]:
    """(page, code) of every ``language`` block of every page."""
    return [(name, code) for name, text in PAGES.items()
            for code in re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)]


def test_errata_table_is_the_commands_output():
    table = subprocess.run([sys.executable, "-m", "codegen", "check-paper"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.strip()
    assert table in page("paper")


def test_section_iv_tables_are_the_committed_summary():
    from ftsm_fast.paper.reproduce import summary_table

    summary = json.loads((DOCS / "figures" / "summary.json").read_text())
    assert summary_table(summary) in page("paper")


def test_benchmark_page_includes_the_committed_results():
    from benchmarks.harness import markdown

    assert "```{include} benchmarks.md" in page("performance")
    # the tables are the committed JSON's, as `python -m benchmarks --json … --md …` writes both
    results = json.loads((DOCS / "benchmarks.json").read_text())
    assert (DOCS / "benchmarks.md").read_text().strip() == markdown(results).strip()


def test_embedding_page_includes_the_committed_per_sample_costs():
    from benchmarks.embedding import markdown

    assert "```{include} embedding_benchmarks.md" in page("embedding")
    results = json.loads((DOCS / "embedding_benchmarks.json").read_text())
    assert (DOCS / "embedding_benchmarks.md").read_text().strip() == markdown(results).strip()


def test_regressor_form_table_is_the_committed_counts():
    from benchmarks.regressor_ops import markdown

    assert "```{include} regressor_ops.md" in page("performance")
    rows = json.loads((DOCS / "regressor_ops.json").read_text())
    assert (DOCS / "regressor_ops.md").read_text().strip() == markdown(rows).strip()


def test_gain_tables_are_the_registry():
    from ftsm_fast import load_model
    from ftsm_fast.core.gains import gain_table

    arm = load_model("arm3")
    for kernel in ("step", "step_free"):
        assert gain_table(arm, kernel) in page("kernels"), kernel


@pytest.mark.parametrize("index", range(len(blocks("python"))),
                         ids=[f"{name}-{k}" for k, (name, _) in enumerate(blocks("python"))])
def test_python_block_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    name, code = blocks("python")[index]
    exec(compile(code, f"{name} python block", "exec"), {})


#: what each shown command prefix runs: the module's parser
PREFIXES = {"python -m ": None, "ftsm-fast ": "ftsm_fast", "ftsm-codegen ": "codegen"}


def commands() -> list[str]:
    """Every ``python -m …``, ``ftsm-fast …`` and ``ftsm-codegen …`` the pages show, in code
    blocks and in inline code, as ``python -m MODULE …``."""
    found = []
    for _, block in blocks("bash"):
        for line in block.splitlines():
            for part in line.split("#")[0].split("&&"):
                found.append(part.strip())
    found += [" ".join(c.split())  # inline code may wrap
              for c in re.findall(r"`((?:python -m|ftsm-fast|ftsm-codegen) [^`]+)`", ALL)]
    shown = []
    for c in found:
        for prefix, module in PREFIXES.items():
            if c.startswith(prefix):
                shown.append(c if module is None else f"python -m {module} {c[len(prefix):]}")
    found = shown
    # usage lines (placeholders such as DIR or [--out ROOT]) are syntax, not commands
    placeholder = re.compile(r"\b[A-Z]{3,}\b|\[|\||…|<")
    return sorted({c for c in found if not placeholder.search(c)})


PARSERS = {"ftsm_fast": "ftsm_fast.__main__", "codegen": "codegen.__main__",
           "benchmarks": "benchmarks.__main__"}


@pytest.mark.parametrize("command", commands())
def test_command_parses(command, tmp_path, monkeypatch):
    import importlib

    words = shlex.split(command)
    words = words[:words.index(">")] if ">" in words else words
    module = words[2]
    if module in ("pytest", "sphinx"):
        return  # test_ci_runs_the_readme_test_command, test_docs_site_builds_with_…
    if len(words) == 3:
        return  # a module named in a sentence (``python -m codegen``), not a command
    monkeypatch.chdir(tmp_path)  # --out folders are created (and checked) at parse time
    module = PARSERS.get(module, module)
    importlib.import_module(module).build_parser().parse_args(words[3:])


def test_files_and_folders_the_pages_name_exist():
    for path in re.findall(r"`((?:src|codegen|generated|examples|benchmarks|tests|docs)/[^`* ]+)`",
                           ALL):
        if "<" in path or "{" in path:
            continue
        assert (REPO / path).exists(), path
    for name, text in PAGES.items():  # figures and links, relative to the page
        base = REPO / name
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if not target.startswith("http"):
                assert (base.parent / target).exists(), (name, target)


def test_readme_fits_one_screen_of_steps_and_links_into_the_docs():
    assert len(README.encode()) <= 12 * 1024, len(README.encode())
    assert "LICENSE" in README and "CITATION.cff" in README
    for name in ("getting_started", "own_robot", "campaigns", "embedding", "api", "cli"):
        assert f"docs/{name}.md" in README, name


@pytest.mark.slow
def test_docs_site_builds_with_warnings_as_errors(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", str(DOCS), str(tmp_path / "html")], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-5000:]
    for name in PAGES:
        if name.startswith("docs/"):
            assert (tmp_path / "html" / Path(name).with_suffix(".html").name).exists(), name


def test_ci_runs_the_readme_test_command():
    readme = README.splitlines()
    cmd = next(line.strip() for line in readme if line.strip().startswith("python -m pytest"))
    assert cmd in (REPO / ".ci" / "run").read_text()


def inline_calls() -> list[str]:
    """Inline code of the pages that calls our API (placeholders such as <name> excepted)."""
    spans = re.findall(r"`((?:arm|ftsm_fast|gain_vector)[\w.]*\([^`]*\))`", ALL)
    return sorted({s for s in spans if "<" not in s})


@pytest.mark.parametrize("call", inline_calls())
def test_inline_call_runs(call):
    import numpy as np

    import ftsm_fast
    from ftsm_fast.core.gains import gain_vector

    arm = ftsm_fast.load_model("arm3", backend="casadi" if "casadi" in call else "numba")
    eval(call, {"arm": arm, "ftsm_fast": ftsm_fast, "gain_vector": gain_vector, "np": np,
                "name": "step", "params": arm.params})


def _campaigns() -> list[Path]:
    return sorted(p.parent for p in (REPO / "docs" / "campaigns").glob("*/summary.json"))


def test_campaign_tables_are_the_committed_summaries():
    from ftsm_fast.campaign import summary_markdown

    assert _campaigns()
    for folder in _campaigns():
        summary = json.loads((folder / "summary.json").read_text())
        table = summary_markdown(summary)
        assert (folder / "summary.md").read_text().strip() == table, folder.name
        assert f"```{{include}} campaigns/{folder.name}/summary.md" in page("campaigns"), \
            folder.name


@pytest.mark.parametrize("folder", _campaigns(), ids=lambda p: p.name)
def test_committed_campaign_results_come_from_the_example_spec(folder):
    """Every field the example spec gives is what the committed campaign ran (the model's own
    checks need its build, which a user's robot has only after its build command)."""
    import tomllib

    spec = tomllib.loads((REPO / "examples" / "campaigns" / f"{folder.name}.toml").read_text())
    _same_campaign(spec, json.loads((folder / "spec.json").read_text()), folder.name)


def _same_campaign(spec: dict, ran: dict, name: str) -> None:
    """Every campaign field of the TOML ``spec`` is what ``ran`` (a spec.json's) holds."""
    spec = dict(spec)
    sweep = spec.pop("sweep", None)
    assert ran["sweep_field"] == (sweep["field"] if sweep else None)
    if sweep:
        assert ran["levels"] == [float(v) for v in sweep["levels"]]
    for key, value in spec.items():
        if isinstance(value, dict) and key in ("uncertainty", "realism", "gains", "track"):
            for k, v in value.items():
                assert ran[key][k] == v, (name, key, k)
        else:
            assert ran[key] == value, (name, key)


def _tunes() -> list[Path]:
    return sorted(p.parent for p in (REPO / "docs" / "tuning").glob("*/summary.json"))


def test_tuning_tables_are_the_committed_summaries():
    """Each tune's summary.md is its summary.json's table and is on the tuning page; the study
    table of the page and of the README is ``study_table`` of the committed summaries."""
    from ftsm_fast.tuning import study_table, summary_markdown

    summaries = {}
    for folder in _tunes():
        summary = json.loads((folder / "summary.json").read_text())
        assert (folder / "summary.md").read_text().strip() == summary_markdown(summary), \
            folder.name
        assert f"```{{include}} tuning/{folder.name}/summary.md" in page("tuning"), folder.name
        for figure in ("history.png", "pareto.png", "best.toml"):
            assert (folder / figure).is_file(), (folder.name, figure)
        summaries[folder.name] = summary
    assert len(summaries) >= 7
    table = study_table(summaries)
    assert table in page("tuning") and table in README


@pytest.mark.parametrize("folder", _tunes(), ids=lambda p: p.name)
def test_committed_tunes_come_from_the_example_spec(folder):
    import tomllib

    spec = tomllib.loads((REPO / "examples" / "tuning" / f"{folder.name}.toml").read_text())
    ran = json.loads((folder / "spec.json").read_text())
    tune = spec.pop("tune")
    _same_campaign(spec, ran["campaign"], folder.name)
    gains = tune.pop("gains")
    assert [d["gain"] for d in ran["space"]] == list(gains), folder.name
    compare = tune.pop("compare", {})
    for label, values in compare.items():
        for k, v in values.items():
            assert ran["compare"][label][k] == v, (folder.name, label, k)
    for key, value in tune.items():
        assert ran[key] == value, (folder.name, key)


def test_identification_tables_are_the_committed_results():
    """Each table of the identification page is its script's markdown of the committed JSON
    (the scripts are the commands the page shows), and the README's is the comparison's."""
    examples = REPO / "examples" / "identification"
    sys.path[:0] = [str(examples), str(examples / "double_pendulum")]
    try:
        import close_the_loop
        import compare
        import mujoco_truth
    finally:
        del sys.path[:2]
    results = DOCS / "identification"
    from benchmarks import identification as benchmark

    for name, module in (("comparison", compare), ("synthetic", mujoco_truth),
                         ("closed_loop", close_the_loop), ("benchmark", benchmark)):
        data = json.loads((results / f"{name}.json").read_text())
        assert (results / f"{name}.md").read_text() == module.markdown(data), name
        assert f"```{{include}} identification/{name}.md" in page("identification"), name
    table = (results / "comparison.md").read_text().split("\n\n")[0]
    assert table in README


def test_deploy_report_is_the_committed_run():
    """The deploy page's table is ``franka_report.markdown`` of the committed report.json (the run
    its command wrote), and the README holds that table."""
    from ftsm_fast.deploy.report import markdown

    results = DOCS / "deploy"
    summary = json.loads((results / "report.json").read_text())
    text = (results / "report.md").read_text()
    assert text == markdown(summary)
    assert "```{include} deploy/report.md" in page("deploy")
    assert summary["settings"]["modes"] == ["step", "pd", "impedance"]
    table = text.split("\n\n")[2]
    assert table.startswith("| mode |") and table in README
    bench = json.loads((results / "benchmark.json").read_text())
    from benchmarks import deploy as benchmark

    assert (results / "benchmark.md").read_text() == benchmark.markdown(bench)
    assert "```{include} deploy/benchmark.md" in page("deploy")


def test_the_cli_page_lists_every_command_in_plain_markdown():
    """Read without Sphinx, the CLI page still names every command and what it does (the
    parsers' own help), before the generated sections."""
    from codegen.__main__ import build_parser as codegen_parser
    from ftsm_fast.__main__ import build_parser as ftsm_parser

    text = page("cli")
    for prog, build in (("python -m ftsm_fast", ftsm_parser), ("python -m codegen",
                                                               codegen_parser)):
        sub = next(a for a in build()._actions if a.__class__.__name__ == "_SubParsersAction")
        table = text[text.index(f"| {prog} … | what it does |"):]
        for choice in sub._choices_actions:
            assert f"| `{choice.dest}` | {choice.help} |" in table.split("\n\n")[0], \
                choice.dest
    assert text.index("| python -m codegen … |") < text.index("```{eval-rst}")
    assert page("api").split("```")[0].count("load_model") >= 1


def test_realaigym_tables_are_the_committed_results():
    from benchmarks.realaigym import markdown, tvlqr_table

    folder = DOCS / "realaigym"
    assert "```{include} realaigym/tvlqr.md" in page("realaigym")
    assert (folder / "tvlqr.md").read_text() == tvlqr_table(folder)
    assert "```{include} realaigym/benchmark.md" in page("realaigym")
    results = json.loads((folder / "benchmark.json").read_text())
    assert (folder / "benchmark.md").read_text().strip() == markdown(results).strip()
