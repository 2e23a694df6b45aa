"""How estimates are written in tables: value, then the 95 % interval in brackets."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from compare.results.stats import Estimate
from compare.suites.map_modes import IMAGE, ORACLE, PERCEIVED

if TYPE_CHECKING:
    from compare.results.summary import Summary

MISSING = "-"
#: The words tables use for what a planner planned on (``Summary.map_seen``).
MAP_SEEN = {ORACLE: "true map", PERCEIVED: "perceived map", IMAGE: "image"}
#: What the "map seen" column means, for a table's caption.
MAP_SEEN_NOTE = (
    "map seen is what the planner planned on (the true cost grid, the grid terrain.perceive estimated from the image, "
    "or the image itself for learned planners, whose rollouts run on the true map); every path is judged on the true map"
)
#: What the "shorter %" column means, for a table's caption.
SHORTER_NOTE = "shorter %: solved below the 8-connected optimum (any-angle paths), not counted in optimal %"


def _number(x: float, digits: int) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if math.isnan(x):
        return "nan"
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text  # no "-0.000"


def _with_sign(text: str) -> str:
    return text if text.startswith("-") or text == "nan" else "+" + text


def _adaptive(x: float) -> str:
    """Times: three significant digits, whatever the magnitude."""
    if math.isinf(x) or math.isnan(x) or x == 0:
        return _number(x, 0)
    return f"{x:.{max(0, 2 - math.floor(math.log10(abs(x))))}f}"


def map_seen(mode: str | None) -> str:
    """A planner's ``Summary.map_seen`` entry in a table's words."""
    return MAP_SEEN.get(mode, MISSING) if mode else MISSING


def with_interval(estimate: Estimate | None, value: callable, ci: bool = True) -> str:
    if estimate is None:
        return MISSING
    text = value(estimate.value)
    if ci and estimate.low is not None and estimate.high is not None:
        text += f" [{value(estimate.low)}, {value(estimate.high)}]"
    return text


def percent(estimate: Estimate | None, ci: bool = True) -> str:
    """A rate in percent: ``94.0 [90.1, 97.2]``."""
    return with_interval(estimate, lambda x: _number(100.0 * x, 1), ci)


def fixed(estimate: Estimate | None, digits: int = 3, ci: bool = True) -> str:
    return with_interval(estimate, lambda x: _number(x, digits), ci)


def signed_percent(estimate: Estimate | None, ci: bool = True) -> str:
    """A difference of rates in percentage points: ``+2.0 [-1.0, +5.1]``."""
    return with_interval(estimate, lambda x: _with_sign(_number(100.0 * x, 1)), ci)


def signed(estimate: Estimate | None, digits: int = 3, ci: bool = True) -> str:
    return with_interval(estimate, lambda x: _with_sign(_number(x, digits)), ci)


def timing(estimate: Estimate | None, ci: bool = True) -> str:
    return with_interval(estimate, _adaptive, ci)


def ratio(estimate: Estimate | None, ci: bool = True) -> str:
    """A time ratio: ``0.42x [0.40, 0.45]``."""
    return with_interval(estimate, lambda x: _adaptive(x) + "x", ci)


def first_moves_text(summary: Summary, label: str, k: int) -> str:
    """The time to the first moves, marked ``(whole)`` where the planner gives whole paths only (it is then its total time)."""
    text = timing(summary.get(label, k, "first20_ms"), ci=False)
    return text if label in summary.prefix_planners or text == MISSING else f"{text} (whole)"


def threads_text(threads: list[int]) -> str:
    """The thread budget of a run's invocations, in words."""
    if not threads:
        return "not recorded (the run is older than the record)"
    if len(threads) == 1:
        return f"{threads[0]} thread{'s' if threads[0] > 1 else ''}"
    return f"{', '.join(map(str, threads))} threads in different invocations (their times are not comparable)"
