"""Scores of a learned policy on an expert dataset: what training reports after each epoch and the paper table.

* accuracy: fraction of labelled cells whose argmax action is *an* optimal
  action (every tie counts; labelled = reachable, free, not the goal);
* strict accuracy: fraction whose argmax equals the canonical label (the
  lowest-index optimal action), the single-label definition the paper uses;
* success rate: fraction of rollouts that reach the goal;
* %Opt: fraction of rollouts whose cost equals the optimum (a failed rollout
  is not optimal), by the rule the comparison harness uses too:
  :func:`terrain.moves.at_optimum`;
* modal action share: fraction of labelled cells given the most common
  action, the sign of a training run that collapsed to one output.

All functions take plain arrays.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from planners.plan import Status
from terrain.moves import at_optimum

#: The action of a cell a policy has none for (a plan on an estimated map that does not reach it).
NO_ACTION = -1


def _fraction(hits: int, total: int) -> float:
    return float(hits) / total if total else float("nan")


def accuracy_counts(actions: np.ndarray, action_mask: np.ndarray) -> tuple[int, int]:
    """(correct, labelled): cells whose action's bit is set in the optimal-action mask, out of cells with any bit.

    A negative action (:data:`NO_ACTION`: a plan that does not reach the cell) is never correct.
    """
    actions = np.asarray(actions, dtype=np.int64)
    mask = np.asarray(action_mask, dtype=np.uint8)
    if actions.shape != mask.shape:
        raise ValueError(f"actions {actions.shape} and action masks {mask.shape} differ in shape")
    labelled = mask != 0
    hit = ((mask.astype(np.int64) >> np.maximum(actions, 0)) & 1) * (actions >= 0)
    return int(hit[labelled].sum()), int(labelled.sum())


def strict_counts(actions: np.ndarray, label: np.ndarray) -> tuple[int, int]:
    """(correct, labelled): cells whose action equals the canonical label, out of cells with a label (>= 0)."""
    actions = np.asarray(actions, dtype=np.int64)
    label = np.asarray(label, dtype=np.int64)
    if actions.shape != label.shape:
        raise ValueError(f"actions {actions.shape} and labels {label.shape} differ in shape")
    labelled = label >= 0
    return int((actions == label)[labelled].sum()), int(labelled.sum())


def modal_action_share(actions: np.ndarray, action_mask: np.ndarray) -> float:
    """Fraction of labelled cells whose action is the most common one: 1.0 for a policy that gives one action everywhere.

    A trained policy spreads its actions over the directions its goals lie in
    (0.15-0.25 for the medium grid networks); a run that collapsed to a
    constant output scores 1.0 (DCNN at lr 2e-3, docs/reproduction.md).
    :data:`NO_ACTION` is not an action; no labelled cell gives 0.
    """
    actions = np.asarray(actions, dtype=np.int64)
    labelled = np.asarray(action_mask) != 0
    chosen = actions[labelled]
    counts = np.bincount(chosen[chosen >= 0], minlength=1)
    return float(counts.max() / max(int(labelled.sum()), 1))


def accuracy(actions: np.ndarray, action_mask: np.ndarray) -> float:
    """Fraction of labelled cells where the chosen action is optimal (ties allowed)."""
    return _fraction(*accuracy_counts(actions, action_mask))


def strict_accuracy(actions: np.ndarray, label: np.ndarray) -> float:
    """Fraction of labelled cells where the chosen action equals the canonical label."""
    return _fraction(*strict_counts(actions, label))


def success_rate(statuses: Iterable[Status | str]) -> float:
    """Fraction of rollouts that reached the goal."""
    statuses = [Status(s) for s in statuses]
    return _fraction(sum(s is Status.SOLVED for s in statuses), len(statuses))


def optimal_counts(costs: np.ndarray, optimal: np.ndarray) -> tuple[int, int]:
    """(optimal, rollouts): rollouts whose cost equals the optimum (:func:`terrain.moves.at_optimum`)."""
    hit = at_optimum(costs, optimal)
    return int(hit.sum()), int(hit.size)


def optimal_rate(costs: np.ndarray, optimal: np.ndarray) -> float:
    """%Opt as a fraction: rollouts whose cost equals the optimum."""
    return _fraction(*optimal_counts(costs, optimal))
