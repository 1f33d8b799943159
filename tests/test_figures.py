"""abm.studies.figures against the hand-made store of test_analysis: what is drawn equals the data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import PathCollection

from abm.studies import analysis
from abm.studies import figures
from abm.config import FitnessConfig
from test_analysis import CAMPAIGN, FITNESS, TILES, build_store


@pytest.fixture()
def hand_store(tmp_path):
    root = tmp_path / "store"
    build_store(root)
    return root


def _hlines(ax):
    return [ln for ln in ax.get_lines() if len(set(ln.get_ydata())) == 1 and len(ln.get_ydata()) == 2]


def test_figure4_points_boxes_and_worst_case(hand_store):
    fig = figures.figure4_fitness(hand_store, CAMPAIGN)
    (ax,) = fig.axes
    points = [c for c in ax.collections if isinstance(c, PathCollection) and len(c.get_offsets())]
    drawn = np.sort(np.concatenate([c.get_offsets()[:, 1] for c in points]))
    assert np.array_equal(drawn, np.sort(np.concatenate([v for v in FITNESS.values()])))
    assert len(points) == len(FITNESS)  # one jittered cloud per cell
    worst = [ln.get_ydata()[0] for ln in _hlines(ax)]
    assert 16000.0 in worst
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.40", "0.52"]
    assert "(s" in ax.get_ylabel() and "fill ratio" in ax.get_xlabel()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[:4] == ["u-/empirical", "u-/optimized_u_minus", "u+/empirical", "u+/optimized_u_plus"]


def test_figure4_worst_case_follows_the_fitness_config(hand_store):
    fig = figures.figure4_fitness(hand_store, CAMPAIGN, fitness=FitnessConfig(penalty_s=1000.0))
    assert 4000.0 in [ln.get_ydata()[0] for ln in _hlines(fig.axes[0])]


def test_figure5_panels_plot_the_swarm_average_belief(hand_store):
    fig = figures.figure5_belief(hand_store, CAMPAIGN, n_tiles=TILES)
    assert [ax.get_title() for ax in fig.axes] == ["u-, f = 0.52", "u+, f = 0.52"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time (s)" and "P(f < 0.5)" in ax.get_ylabel()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    bc = analysis.belief_coverage(hand_store, CAMPAIGN, 0.52, n_tiles=TILES)
    expected = bc.filter(bc["group"] == "u-/empirical").sort("t_s")
    assert np.allclose(lines["u-/empirical belief"].get_ydata(), expected["belief_mean"].to_numpy())
    seeds = np.arange(6)
    assert np.allclose(lines["u-/empirical coverage"].get_ydata(),
                       [np.mean((10 * (t + 1) + seeds) / TILES) for t in range(3)])


def test_figure5_needs_series(tmp_path):
    root = tmp_path / "store"
    build_store(root, with_series=False)
    assert figures.figure5_belief(root, CAMPAIGN) is None


def test_figure6_log_bins_count_every_run_at_052(hand_store):
    fig = figures.figure6_histograms(hand_store, CAMPAIGN, n_bins=10)
    assert len(fig.axes) == 2
    for ax, mode in zip(fig.axes, ("u-", "u+")):
        assert ax.get_xscale() == "log" and ax.get_xlabel().startswith("fitness (s")
        heights = sum(p.get_height() for p in ax.patches)
        n = sum(len(v) for (g, f), v in FITNESS.items() if f == 0.52 and g.startswith(mode))
        assert heights == n
        assert 16000.0 in [ln.get_xdata()[0] for ln in ax.get_lines()]
    edges = figures.log_bins(np.array([10.0, 1000.0]), 2)
    assert np.allclose(edges, [10.0, 100.0, 1000.0])


def test_figure6_falls_back_to_the_nearest_fill_ratio(tmp_path):
    root = tmp_path / "store"
    build_store(root)
    fig = figures.figure6_histograms(root, CAMPAIGN, fill_ratio=0.45)
    assert fig.axes[0].get_title() == "u-, f = 0.40"


def test_save_figures_writes_pngs(hand_store, tmp_path):
    out = tmp_path / "fig"
    paths = figures.save_figures(hand_store, CAMPAIGN, out, n_tiles=TILES, dpi=50)
    assert sorted(paths) == ["figure4_fitness", "figure5_belief", "figure6_histograms"]
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{k}.png" for k in paths)
    for p in paths.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
