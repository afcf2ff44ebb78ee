"""The figures read at a glance: a joint keeps its colour and its reference is dashed in it;
s and σ sit on a symmetric log axis with the ±0.01 band drawn; more than three joints get one
panel each; a campaign's sweep axis carries its unit."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.colors as mcolors
import pytest

from ftsm_fast import run_scenario
from ftsm_fast.sim import plots

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def figures(monkeypatch, tmp_path):
    """The figures a plotting function makes, by file name, kept open."""
    made = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: made.setdefault(path.name, fig)
                        and path.name)
    return made


def _lines(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_a_reference_is_dashed_in_its_joints_colour_and_the_manifolds_show_the_band(figures,
                                                                                    tmp_path):
    plots.scenario_figures(run_scenario("A1", duration=0.5), tmp_path)
    lines = _lines(figures["A1_positions.png"].axes[0])
    for j in (1, 2):  # labelled by the description's joint names
        q, ref = lines[f"joint{j}"], lines[f"joint{j}, reference"]
        assert ref.get_linestyle() == "--"
        assert mcolors.same_color(q.get_color(), ref.get_color())
    assert not mcolors.same_color(lines["joint1"].get_color(), lines["joint2"].get_color())
    manifolds = figures["A1_manifolds.png"].axes
    for ax in manifolds[1:]:
        assert ax.get_yscale() == "symlog"
        band = [p for p in ax.patches if p.get_label() == "±0.01"]
        assert band and band[0].get_extents().height > 0
    u = _lines(figures["A1_control.png"].axes[0])
    assert mcolors.same_color(u["u joint1"].get_color(), lines["joint1"].get_color())


@pytest.mark.slow
def test_seven_joints_get_one_panel_each_on_log_axes(figures, tmp_path):
    plots.scenario_figures(run_scenario("track", model="panda", duration=0.2), tmp_path)
    errors = [ax for ax in figures["panda_track_errors.png"].axes if ax.get_visible()]
    assert len(errors) == 7 and all(ax.get_yscale() == "log" for ax in errors)
    assert [len(ax.get_lines()) for ax in errors] == [1] * 7
    torques = [ax for ax in figures["panda_track_control.png"].axes if ax.get_visible()]
    assert len(torques) == 7


def test_a_campaign_sweep_axis_carries_its_unit(figures, tmp_path):
    summary = json.loads((REPO / "docs" / "campaigns" / "payload" / "summary.json").read_text())
    empty = {metric: (None, {}) for metric in ("rms_error", "max_abs_u")}
    plots.campaign_figures(summary, empty, tmp_path)
    assert figures["success_rate.png"].axes[0].get_xlabel() == "uncertainty.payload [kg]"
    assert plots.sweep_unit("uncertainty.masses") == "relative spread"
    assert plots.sweep_unit("realism.detection_delay") == "s"


def test_figures_of_two_models_carry_their_names_and_their_joints(figures, tmp_path):
    """A second model's track figures never overwrite the first's; the legends are the URDF's
    joint names."""
    plots.scenario_figures(run_scenario("track", model="ur5", duration=0.1), tmp_path)
    plots.scenario_figures(run_scenario("track", model="panda", duration=0.1), tmp_path)
    assert {"ur5_track_positions.png", "panda_track_positions.png"} <= set(figures)
    assert "shoulder_pan_joint" in _lines(figures["ur5_track_positions.png"].axes[0])
    assert "panda_joint1" in _lines(figures["panda_track_positions.png"].axes[0])
