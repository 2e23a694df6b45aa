"""The report's figures draw what the run holds: one quality panel per map family, legends only for what is drawn.

Checked on the data the figures are given and on the artists they make,
never on pixels.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from compare.presentation import figures
from compare.results.stats import Estimate
from compare.results.summary import ALL, Summary

PLANNERS = ["astar", "theta_star", "dbcnn-coord-ctx"]
#: family -> planner -> (success, optimal, shorter, score): the learned planner strong on one family only.
QUALITY = {
    "rects": {"astar": (1.0, 1.0, 0.0, 1.0), "theta_star": (1.0, 0.0625, 0.9375, 1.04), "dbcnn-coord-ctx": (0.9, 0.9, 0.0, 0.9)},
    "random": {"astar": (1.0, 1.0, 0.0, 1.0), "theta_star": (1.0, 0.0, 1.0, 1.05), "dbcnn-coord-ctx": (0.1, 0.1, 0.0, 0.1)},
    "maze": {"astar": (1.0, 1.0, 0.0, 1.0), "theta_star": (1.0, 1.0, 0.0, 1.0), "dbcnn-coord-ctx": (0.0, 0.0, 0.0, 0.0)},
}
METRICS = ("success_rate", "optimal_rate", "shorter_rate", "score")


def _summary(quality: dict[str, dict[str, tuple[float, ...]]], k: int = 4, queries: int = 16) -> Summary:
    families = list(quality)
    summary = Summary(None, PLANNERS, [k], families, PLANNERS[0])
    pooled = {p: np.mean([quality[f][p] for f in families], axis=0) for p in PLANNERS}
    groups = [*((f, quality[f]) for f in families), *([(ALL, pooled)] if len(families) > 1 else [])]
    for family, values in groups:
        n = queries * (len(families) if family == ALL else 1)
        for planner, row in values.items():
            for metric, value in zip(METRICS, row):
                summary.aggregates[(planner, k, ALL if len(families) == 1 else family, metric)] = Estimate(float(value), None, None, n)
    return summary


def test_a_mixed_suite_gets_one_quality_panel_per_family_with_that_familys_numbers() -> None:
    summary = _summary(QUALITY)
    panels = figures.quality_panels(summary, 4)
    assert [p.family for p in panels] == ["rects", "random", "maze"] and all(p.queries == 16 for p in panels)
    for panel in panels:
        assert panel.metrics == METRICS and list(panel.bars) == PLANNERS
        assert {p: tuple(e.value for e in bars) for p, bars in panel.bars.items()} == QUALITY[panel.family]
    figure = figures.quality_bars(summary, 4)
    axes = [ax for ax in figure.axes if ax.patches]
    assert [ax.get_title(loc="left").split(" maps")[0] for ax in axes] == ["rects", "random", "maze"]
    for ax, family in zip(axes, QUALITY):
        heights = [bar.get_height() for bar in ax.patches]  # planner by planner, each over the metrics
        assert heights == pytest.approx([v for p in PLANNERS for v in QUALITY[family][p]])


def test_a_single_family_run_has_one_panel_and_no_shorter_group_without_any_angle_paths() -> None:
    summary = _summary({"rects": {p: (1.0, 1.0, 0.0, 1.0) for p in PLANNERS}})
    [panel] = figures.quality_panels(summary, 4)
    assert panel.family == ALL and "shorter_rate" not in panel.metrics
    assert len([ax for ax in figures.quality_bars(summary, 4).axes if ax.patches]) == 1


def _legend(paths: dict, solved: dict, cost: np.ndarray) -> list[str]:
    starts = np.array([[0, 0], [4, 4]])
    figure = figures.sample_paths(SimpleNamespace(planners=list(solved)), {"cost": cost}, starts, (2, 2), paths, solved, "t")
    return [text.get_text() for text in figure.legends[0].get_texts()]


def test_path_legends_name_only_what_was_drawn() -> None:
    open_map = np.ones((5, 5))
    walled = open_map.copy()
    walled[0, 4] = np.inf
    to_goal = ("cells", np.array([[0, 0], [1, 1], [2, 2]]))
    towards = ("cells", np.array([[4, 4], [3, 3]]))
    # astar found no path for rover 1, so nothing of it is drawn but its start
    no_path = _legend({"astar": {0: to_goal}}, {"astar": {0}}, open_map)
    assert no_path == ["start", "goal", "start of a failed query"]
    stopped = _legend({"dbcnn": {0: to_goal, 1: towards}}, {"dbcnn": {0}}, walled)
    assert stopped == ["start", "goal", "obstacle (ground truth)", "start of a failed query", "path of a failed query"]
    all_failed = _legend({"dbcnn": {1: towards}}, {"dbcnn": set()}, open_map)
    assert all_failed == ["goal", "start of a failed query", "path of a failed query"]
