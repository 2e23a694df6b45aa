"""Confidence intervals: a seeded cluster bootstrap over maps, percentile method.

Queries that share a map are not independent (one hard map makes all its
queries hard), so the unit that is resampled is the map: each resample draws
as many maps as there are, with replacement, and keeps all their queries.
Each map's weight in a resample is how often it was drawn, so a statistic is
computed from per-map sums (means) or from weighted sorted values (medians)
without copying data.  The 95 % interval is the 2.5th to 97.5th percentile of
the resampled statistic.  With a single map there is nothing to resample and
no interval is given.

The resample weights depend only on the seed and the number of maps, so every
planner and every metric of a run is bootstrapped over the same resamples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.seeds import BOOTSTRAP_STREAM, stream

RESAMPLES = 2000
LEVEL = 0.95
#: Largest number of weights a median resample batch may hold at once.
_BATCH_CELLS = 2_000_000


@dataclass(frozen=True)
class Estimate:
    """A statistic with its bootstrap interval (None when it cannot be formed) and sample size."""

    value: float
    low: float | None
    high: float | None
    n: int


def resample_weights(clusters: int, seed: int, resamples: int = RESAMPLES) -> np.ndarray:
    """(resamples, clusters) draw counts of a cluster bootstrap; each row sums to ``clusters``."""
    rng = np.random.default_rng(stream(seed, BOOTSTRAP_STREAM))
    return rng.multinomial(clusters, np.full(clusters, 1.0 / clusters), size=resamples).astype(np.float64)


def _interval(samples: np.ndarray) -> tuple[float | None, float | None]:
    samples = samples[~np.isnan(samples)]
    if samples.size == 0:
        return None, None
    tail = 100.0 * (1.0 - LEVEL) / 2.0
    low, high = np.percentile(samples, [tail, 100.0 - tail], method="inverted_cdf")  # order statistics: inf-safe
    return float(low), float(high)


def cluster_mean(values: np.ndarray, cluster: np.ndarray, weights: np.ndarray) -> Estimate:
    """Mean of ``values`` (one per query) with a cluster-bootstrap interval.

    ``cluster[i]`` is the map index (0 .. clusters - 1) of value i; ``weights``
    comes from :func:`resample_weights`.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return Estimate(float("nan"), None, None, 0)
    clusters = weights.shape[1]
    sums = np.bincount(cluster, weights=values, minlength=clusters)
    counts = np.bincount(cluster, minlength=clusters).astype(np.float64)
    value = float(sums.sum() / counts.sum())
    if np.count_nonzero(counts) < 2:
        return Estimate(value, None, None, int(values.size))
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = (weights @ sums) / (weights @ counts)
    return Estimate(value, *_interval(boot), int(values.size))


def _weighted_median(sorted_values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per row of ``weights``: the smallest value whose cumulative weight reaches half the total."""
    cumulative = np.cumsum(weights, axis=1)
    half = cumulative[:, -1:] / 2.0
    index = np.argmax(cumulative >= half, axis=1)
    out = sorted_values[index]
    out[cumulative[:, -1] == 0] = np.nan
    return out


def cluster_median(values: np.ndarray, cluster: np.ndarray, weights: np.ndarray) -> Estimate:
    """Median (the lower median: the smallest value with at least half the weight at or below it).

    Values may be +inf (a failed query's optimality ratio); the median is then
    inf exactly when at least half the queries failed.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return Estimate(float("nan"), None, None, 0)
    order = np.argsort(values, kind="stable")
    sorted_values, sorted_cluster = values[order], np.asarray(cluster)[order]
    value = float(_weighted_median(sorted_values, np.ones((1, values.size)))[0])
    if np.unique(sorted_cluster).size < 2:
        return Estimate(value, None, None, int(values.size))
    batch = max(1, _BATCH_CELLS // values.size)
    boot = np.concatenate(
        [_weighted_median(sorted_values, weights[i : i + batch][:, sorted_cluster]) for i in range(0, len(weights), batch)]
    )
    return Estimate(value, *_interval(boot), int(values.size))


def cluster_geometric_mean(values: np.ndarray, cluster: np.ndarray, weights: np.ndarray) -> Estimate:
    """Geometric mean of positive ratios (e.g. time of A over time of B), bootstrapped on the logs."""
    values = np.asarray(values, dtype=np.float64)
    logs = cluster_mean(np.log(values), cluster, weights)
    if logs.n == 0:
        return logs

    def back(x: float | None) -> float | None:
        return None if x is None else float(np.exp(x))

    return Estimate(float(np.exp(logs.value)), back(logs.low), back(logs.high), logs.n)
