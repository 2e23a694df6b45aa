"""The report's figures, drawn from a stored experiment (matplotlib, no display needed).

Conventions shared by every figure: one colour per planner, the same in all
figures; starts are green, goals blue (as in the paper's Fig. 5.1), so planner
colours avoid green and blue; whiskers and bands are 95 % bootstrap CIs.
"""

from __future__ import annotations

import io
import math
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import PIL.Image  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import FuncFormatter, MultipleLocator, NullLocator  # noqa: E402

from compare.results.stats import Estimate  # noqa: E402
from compare.results.summary import ALL, Summary  # noqa: E402
from planners.dijkstra import cost_to_go  # noqa: E402
from terrain import Terrain  # noqa: E402

if TYPE_CHECKING:
    from compare.presentation.site_overview import SiteOverview

#: Planner colours: no green or blue, which mark starts and goals.
PALETTE = ("#d62728", "#ff7f0e", "#9467bd", "#e377c2", "#8c564b", "#bcbd22", "#7f7f7f", "#000000", "#f4a3a8", "#c49c94")
START_COLOUR = "#2ca02c"
GOAL_COLOUR = "#1f3fff"
#: Obstacle cells drawn over an orbital image (ground truth, semi-transparent), and on grid maps.
OBSTACLE_OVERLAY = "#000000"
OBSTACLE_SHADE = 0.33


#: Log-axis tick labels as plain numbers (0.3, 2, 40), not powers of ten.
_PLAIN = FuncFormatter(lambda value, _: f"{value:g}")
#: Minor ticks labelled only at 2 and 5 times a power of ten, so labels never crowd.
_PLAIN_MINOR = FuncFormatter(lambda value, _: f"{value:g}" if f"{value:.0e}"[0] in "25" else "")


def short_label(label: str, width: int = 34) -> str:
    """A planner label fit for a panel title: file paths cut to their file name, wrapped to ``width``."""
    name, _, params = label.partition(":")
    if params:
        parts = []
        for item in params.split(","):
            key, _, value = item.partition("=")
            parts.append(f"{key}={Path(value).name}" if "/" in value else item)
        label = f"{name}: {', '.join(parts)}"
    return "\n".join(textwrap.wrap(label, width, break_long_words=False, break_on_hyphens=False)) or label


def planner_colours(labels: list[str]) -> dict[str, str]:
    return {label: PALETTE[i % len(PALETTE)] for i, label in enumerate(labels)}


def png_bytes(figure: Figure, palette: bool = False) -> bytes:
    """The figure as PNG bytes (and closed); ``palette``: 256 colours, which keeps a photograph's figure a few
    hundred KB instead of megabytes, with no visible loss at this resolution."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    if not palette:
        return buffer.getvalue()
    image = PIL.Image.open(buffer).convert("RGB").quantize(256, method=PIL.Image.Quantize.FASTOCTREE)
    buffer = io.BytesIO()
    image.save(buffer, format="png", optimize=True)
    return buffer.getvalue()


def _whisker(estimate: object) -> tuple[float, float]:
    if estimate is None or estimate.low is None:
        return 0.0, 0.0
    return max(0.0, estimate.value - estimate.low), max(0.0, estimate.high - estimate.value)


#: The quality figure's groups of bars: (aggregate, axis label).
QUALITY_METRICS = (
    ("success_rate", "success"),
    ("optimal_rate", "optimal"),
    ("shorter_rate", "shorter than the\n8-connected optimum"),
    ("score", "score (optimum / cost)"),
)


@dataclass(frozen=True)
class QualityPanel:
    """What one panel of the quality figure draws: a map family's queries (or all of them), one bar per planner and metric."""

    family: str
    queries: int
    metrics: tuple[str, ...]
    bars: dict[str, tuple[Estimate | None, ...]]  # planner -> one estimate per metric


def quality_panels(summary: Summary, k: int) -> list[QualityPanel]:
    """The quality figure's data at K = k: one panel per map family when the run has several, else one for all queries.

    The "shorter" group is there only when some planner went below the 8-connected optimum.
    """
    labels = [p for p in summary.planners if summary.get(p, k, "success_rate") is not None]
    families = summary.families if summary.multi_family else [ALL]
    shorter = any((e := summary.get(p, k, "shorter_rate", f)) is not None and e.value > 0 for p in labels for f in families)
    metrics = tuple(m for m, _ in QUALITY_METRICS if m != "shorter_rate" or shorter)
    panels = []
    for family in families:
        bars = {p: tuple(summary.get(p, k, m, family) for m in metrics) for p in labels}
        counted = [e.n for e in (summary.get(p, k, "success_rate", family) for p in labels) if e is not None]
        panels.append(QualityPanel(family, max(counted, default=0), metrics, bars))
    return panels


def _quality_axes(ax: plt.Axes, panel: QualityPanel, colours: dict[str, str]) -> float:
    """One panel's grouped bars with CI whiskers; returns the highest value or whisker drawn."""
    width = 0.8 / max(1, len(panel.bars))
    top = 1.0
    for i, (label, estimates) in enumerate(panel.bars.items()):
        values = [e.value if e else 0.0 for e in estimates]
        errors = np.array([_whisker(e) for e in estimates]).T.reshape(2, -1)
        top = max([top, *(e.high if e and e.high is not None else (e.value if e else 0.0) for e in estimates)])
        x = np.arange(len(panel.metrics)) + (i - (len(panel.bars) - 1) / 2) * width
        ax.bar(x, values, width * 0.92, yerr=errors, capsize=3, color=colours[label], label=short_label(label, 60), edgecolor="white")
    names = dict(QUALITY_METRICS)
    ax.set_xticks(np.arange(len(panel.metrics)), [names[m] for m in panel.metrics], fontsize=8)
    ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
    return top


def quality_bars(summary: Summary, k: int) -> Figure:
    """Success, optimal and shorter-than-optimum rates and score per planner at K = k, with CIs; one panel per map
    family when the run mixes families, so that a planner's strong and weak families show apart."""
    panels = quality_panels(summary, k)
    colours = planner_colours(summary.planners)
    planners = len(panels[0].bars) if panels else 0
    figure, axes = plt.subplots(len(panels), 1, figsize=(max(5.0, 1.6 + 1.5 * planners * 0.9) + 1.8, 0.8 + 2.5 * len(panels)),
                                sharex=True, sharey=True, squeeze=False, layout="constrained")  # fmt: skip
    top = 1.0
    for ax, panel in zip(axes[:, 0], panels):
        top = max(top, _quality_axes(ax, panel, colours))
        where = "all" if panel.family == ALL else f"{panel.family} maps:"
        ax.set_title(f"{where} {panel.queries} queries", fontsize=9, loc="left")
        ax.set_ylabel("fraction / mean score", fontsize=8)
    axes[0, 0].set_ylim(0, top * 1.08)
    split = " by map family" if len(panels) > 1 else ""
    figure.suptitle(f"Quality{split} (K = {k}; failures count)", fontsize=10)
    figure.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside right upper", fontsize=8, frameon=False)
    figure.supxlabel("whiskers: 95 % cluster-bootstrap CI; a score above 1 is an any-angle path below the grid optimum",
                     x=0.99, ha="right", fontsize=7, color="0.35")  # fmt: skip
    return figure


def scaling(summary: Summary) -> Figure:
    """Median time against the number of rovers K, log-log: setup + planning, and planning alone."""
    colours = planner_colours(summary.planners)
    figure, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for ax, metric, title in (
        (axes[0], "total_ms", "setup + planning for K rovers"),
        (axes[1], "planning_ms", "planning for K rovers (setup excluded)"),
    ):
        for label in summary.planners:
            points = [(k, summary.get(label, k, metric)) for k in summary.ks]
            points = [(k, e) for k, e in points if e is not None and e.value > 0]
            if not points:
                continue
            ks = np.array([k for k, _ in points], dtype=float)
            values = np.array([e.value for _, e in points])
            low = np.array([e.low if e.low is not None else e.value for _, e in points])
            high = np.array([e.high if e.high is not None else e.value for _, e in points])
            ax.plot(ks, values, "o-", color=colours[label], label=short_label(label, 60), lw=1.6, ms=4)
            ax.fill_between(ks, np.maximum(low, values * 1e-3), high, color=colours[label], alpha=0.15, lw=0)
        if len(summary.ks) >= 2:
            k0, k1 = summary.ks[0], summary.ks[-1]
            anchor = ax.get_lines()[0].get_ydata()[0] if ax.get_lines() else 1.0
            ax.plot([k0, k1], [anchor, anchor * k1 / k0], ":", color="0.5", lw=1, label="∝ K (one search per rover)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("rovers sharing one goal, K")
        ax.set_ylabel("median wall time per (map, goal) [ms]")
        ax.set_title(title, fontsize=10)
        ax.set_xticks(summary.ks, [str(k) for k in summary.ks])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_major_formatter(_PLAIN)
        ax.yaxis.set_minor_formatter(_PLAIN_MINOR)
        ax.grid(True, which="both", color="0.92")
    axes[0].legend(fontsize=8, frameon=False)
    figure.suptitle("Multi-rover scaling (bands: 95 % CI of the median)", fontsize=11)
    figure.tight_layout()
    return figure


def _background(ax: plt.Axes, arrays: dict[str, np.ndarray]) -> None:
    """The orbital image when there is one, else the cost grid (obstacles black, costlier cells darker)."""
    cost = arrays["cost"]
    h, w = cost.shape
    if "image" in arrays:
        ax.imshow(arrays["image"], cmap="gray", extent=(0, w, h, 0), interpolation="nearest")
        blocked = np.ma.masked_where(np.isfinite(cost), np.ones_like(cost))
        ax.imshow(blocked, cmap=ListedColormap([OBSTACLE_OVERLAY]), alpha=0.55, extent=(0, w, h, 0), interpolation="nearest")
        return
    finite = cost[np.isfinite(cost)]
    spread = float(finite.max() - finite.min()) if finite.size else 0.0
    # free cells from white (cheapest) to light grey (dearest); obstacles dark grey, so paths stand out on mazes
    shade = np.where(np.isfinite(cost), 1.0 - 0.35 * ((cost - finite.min()) / spread if spread > 0 else 0.0), OBSTACLE_SHADE)
    ax.imshow(shade, cmap="gray", vmin=0, vmax=1, extent=(0, w, h, 0), interpolation="nearest")


def path_xy(kind: str, points: np.ndarray) -> np.ndarray:
    """(x, y) in cells of a stored path: waypoints as they are, (row, col) cells at their centres."""
    return points.astype(np.float64) if kind == "waypoints" else points[:, ::-1] + 0.5


def _draw_path(ax: plt.Axes, kind: str, points: np.ndarray, colour: str, solved: bool) -> None:
    xy = path_xy(kind, points)
    ax.plot(xy[:, 0], xy[:, 1], "-" if solved else "--", color=colour, lw=1.6 if solved else 1.2, alpha=0.95, solid_capstyle="round")


def _nice_step(extent: float) -> float:
    """A 1, 2 or 5 times a power of ten that divides ``extent`` into three to seven ticks."""
    magnitude = 10 ** math.floor(math.log10(extent / 4))
    return next(m * magnitude for m in (1, 2, 5, 10) if extent / (m * magnitude) <= 7)


def _map_axes(ax: plt.Axes, shape: tuple[int, int], meters_per_cell: float | None, panel: int, columns: int,
              panels: int) -> None:  # fmt: skip
    """Ticks in metres from the map's north-west corner when the cell size is known, else in cells; panel ``panel``
    of a grid of ``panels`` in ``columns`` is labelled east below its column's lowest panel, south on the left."""
    scale = meters_per_cell or 1.0
    for axis, cells in ((ax.xaxis, shape[1]), (ax.yaxis, shape[0])):
        axis.set_major_locator(MultipleLocator(_nice_step(cells * scale) / scale))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value * scale:g}"))
    ax.tick_params(labelsize=7, length=2, pad=1)
    unit = "m" if meters_per_cell else "cells"
    if panel + columns >= panels:
        ax.set_xlabel(f"east [{unit}]", fontsize=8)
    if panel % columns == 0:
        ax.set_ylabel(f"south [{unit}] (north up)", fontsize=8)


def sample_paths(summary: Summary, arrays: dict[str, np.ndarray], starts: np.ndarray, goal: tuple[int, int],
                 paths: dict[str, dict[int, tuple[str, np.ndarray]]], solved: dict[str, set[int]], title: str,
                 meters_per_cell: float | None = None) -> Figure:  # fmt: skip
    """One panel per planner on the same map and rovers: solved paths solid, failed ones dashed.

    Starts are green (a cross where the rover failed), the goal a blue star.
    Rows grow south, so north is up; axes are in metres when
    ``meters_per_cell`` is known, else in cells.
    """
    labels = [label for label in summary.planners if label in solved]
    colours = planner_colours(summary.planners)
    cost = arrays["cost"]
    h, w = cost.shape
    columns = min(4, len(labels))
    rows = -(-len(labels) // columns)
    size = 3.2
    figure, axes = plt.subplots(rows, columns, figsize=(size * columns, (size * h / w + 0.25) * rows + 0.7), squeeze=False,
                                layout="constrained")  # fmt: skip
    for ax in axes.ravel()[len(labels):]:
        ax.set_axis_off()
    drawn = {"goal"} | ({"obstacle"} if not np.isfinite(cost).all() else set())
    for i, (ax, label) in enumerate(zip(axes.ravel(), labels)):
        _map_axes(ax, (h, w), meters_per_cell, i, columns, len(labels))
        _background(ax, arrays)
        drawn |= _draw_rovers(ax, starts, paths.get(label, {}), solved[label], colours[label])
        ax.scatter([goal[1] + 0.5], [goal[0] + 0.5], s=110, c=GOAL_COLOUR, marker="*", edgecolors="white", linewidths=0.8, zorder=4)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_title(f"{short_label(label)}: solved {len(solved[label])}/{len(starts)}", fontsize=9, color=colours[label])
    handles = [handle for key, handle in _path_legend(image="image" in arrays).items() if key in drawn]
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False)
    figure.suptitle(title, fontsize=10)
    return figure


def _draw_rovers(ax: plt.Axes, starts: np.ndarray, paths: dict[int, tuple[str, np.ndarray]], solved: set[int], colour: str) -> set[str]:
    """One planner's stored paths and its rovers' starts; returns the :func:`_path_legend` keys of what it drew."""
    drawn = set()
    for rover, (kind, points) in sorted(paths.items()):
        _draw_path(ax, kind, points, colour, rover in solved)
        drawn.add("solved path" if rover in solved else "failed path")
    for key, rovers in (("start", [r for r in range(len(starts)) if r in solved]),
                        ("failed start", [r for r in range(len(starts)) if r not in solved])):  # fmt: skip
        if not rovers:
            continue
        cells = np.asarray(starts)[rovers].reshape(-1, 2)
        style = {"s": 24, "edgecolors": "white"} if key == "start" else {"s": 46, "marker": "X", "edgecolors": "black"}
        ax.scatter(cells[:, 1] + 0.5, cells[:, 0] + 0.5, c=START_COLOUR, linewidths=0.6, zorder=3, **style)
        drawn.add(key)
    return drawn


def _path_legend(image: bool) -> dict[str, Line2D]:
    """Legend entries of the path figure, in their order, keyed by what :func:`sample_paths` drew (planner colours are
    in the panel titles, so solved paths need none)."""
    obstacle = {"color": "black", "alpha": 0.55} if image else {"color": str(OBSTACLE_SHADE)}
    return {
        "start": Line2D([], [], marker="o", ls="", color=START_COLOUR, label="start"),
        "goal": Line2D([], [], marker="*", ls="", color=GOAL_COLOUR, ms=11, label="goal"),
        "obstacle": Line2D([], [], lw=0, marker="s", ms=8, label="obstacle (ground truth)", **obstacle),
        "failed start": Line2D([], [], marker="X", ls="", color=START_COLOUR, markeredgecolor="black", label="start of a failed query"),
        "failed path": Line2D([], [], color="0.3", ls="--", label="path of a failed query"),
    }


#: The overview of a site: inches of the map's longer side, and how light the obstacle shading is.
SITE_INCHES = 8.5
SITE_OBSTACLE_ALPHA = 0.3
#: Line widths (points) of the last and the first planner's paths in the site overview.
SITE_LINE_WIDTHS = (0.9, 1.8)


def _site_background(ax: plt.Axes, overview: SiteOverview) -> None:
    """The colour or gray pixels, obstacle cells lightly shaded, tile boundaries faint."""
    h, w = overview.cost.shape[0] * overview.cell_px, overview.cost.shape[1] * overview.cell_px
    ax.set_facecolor("0.8")  # tiles that stored nothing
    pixels = overview.pixels if overview.pixels.ndim == 3 else np.ma.masked_invalid(overview.pixels)
    ax.imshow(pixels, cmap="gray", vmin=0, vmax=1, extent=(0, w, h, 0), interpolation="antialiased")
    blocked = np.ma.masked_where(~np.isinf(overview.cost), np.ones_like(overview.cost))
    ax.imshow(blocked, cmap=ListedColormap([OBSTACLE_OVERLAY]), alpha=SITE_OBSTACLE_ALPHA, extent=(0, w, h, 0),
              interpolation="nearest")  # fmt: skip
    step = overview.tile_cells * overview.cell_px
    for x in range(step, w, step):
        ax.axvline(x, color="white", lw=0.6, alpha=0.45)
    for y in range(step, h, step):
        ax.axhline(y, color="white", lw=0.6, alpha=0.45)


def _site_widths(count: int) -> list[float]:
    """Line widths from the first planner's (widest, drawn lowest) to the last's, so coinciding paths all show."""
    return [float(width) for width in np.linspace(SITE_LINE_WIDTHS[1], SITE_LINE_WIDTHS[0], count)] if count > 1 else [1.2]


def _site_lines(ax: plt.Axes, overview: SiteOverview, planners: list[str]) -> list[Line2D]:
    """Every planner's paths, solid when solved, dashed when not, over one dark outline layer; their legend entries."""
    colours = planner_colours(planners)
    drawn = [label for label in planners if any(p.label == label for p in overview.paths)]
    handles = []
    for i, (label, width) in enumerate(zip(drawn, _site_widths(len(drawn)))):
        mine = [p for p in overview.paths if p.label == label]
        for solved, style in ((True, "solid"), (False, (0, (3, 2)))):
            lines = [p.xy for p in mine if p.solved == solved]
            ax.add_collection(LineCollection(lines, colors="black", linewidths=width + 1.2, alpha=0.5, zorder=2.0))
            ax.add_collection(LineCollection(lines, colors=colours[label], linewidths=width if solved else 0.8 * width,
                                             linestyles=style, capstyle="round", zorder=2.1 + 0.01 * i))  # fmt: skip
        solved = sum(p.solved for p in mine)
        handles.append(Line2D([], [], color=colours[label], lw=max(width, 1.2),
                              label=f"{short_label(label, 26)}: {solved} of {len(mine)} reached the goal"))  # fmt: skip
    return handles


def site_paths(overview: SiteOverview, planners: list[str], title: str) -> Figure:
    """The stored paths of every tile over the whole site, one colour per planner; north up, axes in metres.

    Solved paths are solid, failed ones dashed, all over a dark outline so
    that they read over bright and dark ground alike; the first planner's
    lines are the widest and lowest, so a later planner's path along the same
    cells leaves it showing at the edges.
    """
    h, w = overview.cost.shape[0] * overview.cell_px, overview.cost.shape[1] * overview.cell_px
    scale = SITE_INCHES / max(h, w)
    figure, ax = plt.subplots(figsize=(w * scale + 3.2, h * scale + 0.9), layout="constrained")
    _site_background(ax, overview)
    handles = _site_lines(ax, overview, planners)
    if overview.starts.size:
        ax.scatter(overview.starts[:, 0], overview.starts[:, 1], s=9, c=START_COLOUR, edgecolors="black", linewidths=0.4, zorder=3)
        ax.scatter(overview.goals[:, 0], overview.goals[:, 1], s=80, c=GOAL_COLOUR, marker="*", edgecolors="white",
                   linewidths=0.7, zorder=4)  # fmt: skip
        handles += [
            Line2D([], [], marker="o", ls="", color=START_COLOUR, markeredgecolor="black", ms=4, label="start"),
            Line2D([], [], marker="*", ls="", color=GOAL_COLOUR, ms=10, label="goal"),
        ]
    if any(not p.solved for p in overview.paths):
        handles.append(Line2D([], [], color="0.2", lw=1.0, ls=(0, (3, 2)), label="path of a failed query"))
    if np.isinf(overview.cost).any():
        handles.append(Line2D([], [], color=OBSTACLE_OVERLAY, lw=0, marker="s", ms=8, alpha=SITE_OBSTACLE_ALPHA,
                              label="obstacle (slope rule of the DEM)"))  # fmt: skip
    if max(overview.cost.shape) > overview.tile_cells:
        handles.append(Line2D([], [], color="0.6", lw=0.8, label=f"tile boundary ({overview.tile_cells} cells)"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False, borderaxespad=0)
    _map_axes(ax, (h, w), overview.meters_per_pixel, 0, 1, 1)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_title("\n".join(textwrap.wrap(title, 120, break_on_hyphens=False)), fontsize=9, loc="left")
    return figure


#: Panels per row of a value-map figure: more in one row would shrink each map below legibility.
VALUE_MAP_COLUMNS = 4


def value_maps(entries: list[tuple[str, np.ndarray]], arrays: dict[str, np.ndarray], goal: tuple[int, int], title: str,
               meters_per_cell: float | None = None) -> Figure:  # fmt: skip
    """Each planner's ``value_map`` next to the exact value (minus the cost-to-go) of the same goal.

    Both are drawn bright where the goal is near, so higher must mean better
    in the planner's map too (true of the learned planners' max-Q values).
    Axes as in :func:`sample_paths`: north up, metres when ``meters_per_cell``
    is known, else cells.
    """
    cost = arrays["cost"]
    h, w = cost.shape
    exact = -cost_to_go(Terrain(cost), goal).cost
    panels = [("exact value: minus the cost-to-go\n(Dijkstra)", exact, "- cost to the goal")]
    panels += [(f"{short_label(label)}\nvalue_map", values, "planner's value (its own units)") for label, values in entries]
    columns = min(len(panels), VALUE_MAP_COLUMNS)
    rows = -(-len(panels) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.0 * columns, (3.4 * h / w + 0.5) * rows), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for i, (ax, (name, values, unit)) in enumerate(zip(axes.flat, panels)):
        shown = np.ma.masked_where(~np.isfinite(cost) | ~np.isfinite(values), values)
        ax.set_facecolor("0.55")
        image = ax.imshow(shown, cmap="viridis", extent=(0, w, h, 0), interpolation="nearest")
        ax.scatter([goal[1] + 0.5], [goal[0] + 0.5], s=90, c=GOAL_COLOUR, marker="*", edgecolors="white", linewidths=0.8)
        ax.set_title(name, fontsize=9)
        _map_axes(ax, (h, w), meters_per_cell, i, columns, len(panels))
        figure.colorbar(image, ax=ax, fraction=0.046, pad=0.03).set_label(unit, fontsize=8)
    figure.suptitle(title + " (bright: closer to the goal; grey: obstacle or no value)", fontsize=10)
    figure.tight_layout(rect=(0, 0, 1, 0.96))
    return figure
