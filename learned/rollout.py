"""Greedy rollouts of a learned policy for K rovers at once.

Each rover repeatedly takes the argmax-Q action of its cell.  The move rule
(:func:`terrain.moves.move_allowed`) is the referee: a move it refuses --
leaving the map, entering an obstacle, cutting an obstacle corner -- ends
that rover with COLLISION.  A rover that steps onto a cell it already visited
is caught in a LOOP (the policy is deterministic per cell, so it would cycle
forever); one that has made ``max_steps`` moves without arriving stops with
STEP_LIMIT; one that reaches the goal is SOLVED.

Both kernels walk every rover in compiled code; the first finds each rover's
outcome, path length and cost, the second writes all paths into one flat
buffer, so K rovers cost one call each, not K Python loops.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit

from planners.plan import CODE, STATUSES, Status
from terrain.moves import ACTION_LENGTHS, ACTION_NAMES, DELTA_COL, DELTA_ROW, move_allowed

#: Outcome codes of a rollout: the Plan's own status codes, so a batch takes them as they are.
SOLVED, COLLISION, LOOP, STEP_LIMIT = (int(CODE[status]) for status in (Status.SOLVED, Status.COLLISION, Status.LOOP, Status.STEP_LIMIT))
#: Why the move rule refused a COLLISION's last move (:attr:`FailureMessages.reasons`).
LEAVES_MAP, ENTERS_OBSTACLE, CUTS_CORNER = 0, 1, 2
_LENGTH = ACTION_LENGTHS.copy()


@njit(cache=True)
def _walk(cost, actions, goal_r, goal_c, starts, max_steps, status, length, total, last_action):
    """Outcome, number of path cells, cost and last attempted action of every rover."""
    h, w = cost.shape
    stamp = np.full(h * w, -1, dtype=np.int64)
    for k in range(starts.shape[0]):
        r = starts[k, 0]
        c = starts[k, 1]
        stamp[r * w + c] = k
        n = 1
        acc = 0.0
        while True:
            if r == goal_r and c == goal_c:
                status[k] = SOLVED
                break
            if n - 1 >= max_steps:
                status[k] = STEP_LIMIT
                break
            a = actions[r, c]
            last_action[k] = a
            if not move_allowed(cost, r, c, a):
                status[k] = COLLISION
                break
            nr = r + DELTA_ROW[a]
            nc = c + DELTA_COL[a]
            acc += _LENGTH[a] * 0.5 * (cost[r, c] + cost[nr, nc])
            r = nr
            c = nc
            n += 1
            if stamp[r * w + c] == k:
                status[k] = LOOP
                break
            stamp[r * w + c] = k
        length[k] = n
        total[k] = acc


@njit(cache=True)
def _fill_paths(actions, starts, length, offsets, out):
    """Write each rover's cells into ``out[offsets[k]: offsets[k] + length[k]]``."""
    for k in range(starts.shape[0]):
        r = starts[k, 0]
        c = starts[k, 1]
        base = offsets[k]
        for i in range(length[k]):
            out[base + i, 0] = r
            out[base + i, 1] = c
            if i + 1 < length[k]:
                a = actions[r, c]
                r += DELTA_ROW[a]
                c += DELTA_COL[a]


@dataclass(frozen=True, eq=False)
class Rollouts:
    """Outcomes of K greedy rollouts: status codes, path cells, costs (inf unless SOLVED)."""

    codes: np.ndarray  # (K,) int8, SOLVED / COLLISION / LOOP / STEP_LIMIT
    lengths: np.ndarray  # (K,) cells on each path, the start included
    costs: np.ndarray  # (K,) float64
    last_actions: np.ndarray  # (K,) the action each rover tried last (-1: none)
    cells: np.ndarray | None = None  # (sum(lengths), 2) int64, all paths back to back
    offsets: np.ndarray | None = None

    def path(self, k: int) -> np.ndarray:
        if self.cells is None or self.offsets is None:
            raise ValueError("these rollouts were run without paths (paths=False)")
        return self.cells[self.offsets[k] : self.offsets[k] + self.lengths[k]]

    def bounds(self) -> np.ndarray:
        """(K + 1,) path k is ``cells[bounds[k]:bounds[k + 1]]``: the offsets of the planners' batched plans."""
        bounds = np.zeros(len(self.codes) + 1, dtype=np.int64)
        bounds[1:] = np.cumsum(self.lengths)
        return bounds

    @property
    def statuses(self) -> list[Status]:
        return [STATUSES[code] for code in self.codes.tolist()]


def greedy_actions(q: np.ndarray) -> np.ndarray:
    """(h, w) int64 argmax action from Q values (8, h, w); the lowest index wins ties."""
    q = np.asarray(q)
    if q.ndim != 3 or q.shape[0] != len(ACTION_NAMES):
        raise ValueError(f"Q values must have shape (8, h, w); got {q.shape}")
    return np.argmax(q, axis=0).astype(np.int64)


def rollout(
    cost: np.ndarray,
    actions: np.ndarray,
    goal: tuple[int, int],
    starts: np.ndarray,
    max_steps: int | None = None,
    paths: bool = True,
) -> Rollouts:
    """Follow ``actions`` (h, w) from every start (K, 2) towards ``goal`` on the map ``cost``.

    Starts must be free cells inside the map. ``max_steps`` None allows
    h * w moves, more than any loop-free path needs.
    """
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    actions = np.ascontiguousarray(actions, dtype=np.int64)
    starts = np.ascontiguousarray(np.asarray(starts, dtype=np.int64).reshape(-1, 2))
    if actions.shape != cost.shape:
        raise ValueError(f"actions {actions.shape} and cost {cost.shape} must have the same shape")
    if actions.size and (actions.min() < 0 or actions.max() >= len(ACTION_NAMES)):
        raise ValueError("actions must be action indices 0..7")
    h, w = cost.shape
    inside = (starts[:, 0] >= 0) & (starts[:, 0] < h) & (starts[:, 1] >= 0) & (starts[:, 1] < w)
    if not inside.all() or not np.isfinite(cost[starts[:, 0], starts[:, 1]]).all():
        raise ValueError("every start must be a free cell inside the map")
    limit = h * w if max_steps is None else int(max_steps)
    if limit < 0:
        raise ValueError(f"max_steps must be non-negative; got {max_steps!r}")
    k = len(starts)
    codes = np.zeros(k, dtype=np.int8)
    lengths = np.zeros(k, dtype=np.int64)
    totals = np.zeros(k, dtype=np.float64)
    last = np.full(k, -1, dtype=np.int64)
    _walk(cost, actions, int(goal[0]), int(goal[1]), starts, limit, codes, lengths, totals, last)
    costs = np.where(codes == SOLVED, totals, math.inf)
    if not paths:
        return Rollouts(codes, lengths, costs, last)
    offsets = np.zeros(k, dtype=np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    cells = np.empty((int(lengths.sum()), 2), dtype=np.int64)
    _fill_paths(actions, starts, lengths, offsets, cells)
    return Rollouts(codes, lengths, costs, last, cells, offsets)


@dataclass(frozen=True, eq=False)
class FailureMessages(Mapping):
    """Why each rover that stopped short of the goal stopped, in words, keyed by rover index.

    The facts (last cell, the move refused and why, moves made) are arrays
    gathered for all rovers at once; a sentence is made only when it is read.
    Formatting 10⁵ sentences would cost more than the 10⁵ rollouts, and a
    rover's message is a diagnosis for a person, not part of its plan.
    """

    rovers: np.ndarray  # (n,) indices of the failed rovers, increasing
    codes: np.ndarray  # (n,) COLLISION / LOOP / STEP_LIMIT
    ends: np.ndarray  # (n, 2) the last cell reached
    actions: np.ndarray  # (n,) the action tried last
    targets: np.ndarray  # (n, 2) the cell it would have entered
    reasons: np.ndarray  # (n,) LEAVES_MAP, ENTERS_OBSTACLE or CUTS_CORNER
    moves: np.ndarray  # (n,) moves made

    def __len__(self) -> int:
        return len(self.rovers)

    def __iter__(self) -> Iterator[int]:
        return iter(self.rovers.tolist())

    def __getitem__(self, rover: int) -> str:
        i = int(np.searchsorted(self.rovers, rover))
        if i == len(self.rovers) or self.rovers[i] != rover:
            raise KeyError(rover)
        r, c = self.ends[i].tolist()
        if self.codes[i] == COLLISION:
            tr, tc = self.targets[i].tolist()
            refused = ("leaves the map", f"enters the obstacle ({tr}, {tc})", "cuts an obstacle corner")[self.reasons[i]]
            return f"argmax action {ACTION_NAMES[self.actions[i]]} at ({r}, {c}) {refused}"
        if self.codes[i] == LOOP:
            return f"the greedy policy returns to ({r}, {c}) and would cycle"
        return f"stopped at ({r}, {c}) after {int(self.moves[i])} moves (step limit)"


def failure_messages(cost: np.ndarray, rollouts: Rollouts) -> FailureMessages:
    """The :class:`FailureMessages` of every rover of ``rollouts`` that was not SOLVED."""
    failed = np.flatnonzero(rollouts.codes != SOLVED)
    ends = rollouts.cells[rollouts.offsets[failed] + rollouts.lengths[failed] - 1]
    actions = np.maximum(rollouts.last_actions[failed], 0)
    targets = ends + np.stack([DELTA_ROW[actions], DELTA_COL[actions]], axis=1)
    h, w = cost.shape
    inside = (targets[:, 0] >= 0) & (targets[:, 0] < h) & (targets[:, 1] >= 0) & (targets[:, 1] < w)
    blocked = np.zeros(len(failed), dtype=bool)
    blocked[inside] = ~np.isfinite(cost[targets[inside, 0], targets[inside, 1]])
    reasons = np.where(~inside, LEAVES_MAP, np.where(blocked, ENTERS_OBSTACLE, CUTS_CORNER))
    return FailureMessages(failed, rollouts.codes[failed], ends, actions, targets, reasons, rollouts.lengths[failed] - 1)
