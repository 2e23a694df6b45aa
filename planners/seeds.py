"""Seeds derived from seeds: every stream of random numbers a run draws, named in one place.

A run's seed feeds several independent draws.  Each has its own spawn key of
``np.random.SeedSequence(seed, spawn_key=key)``, so no two draws share random
numbers and adding a draw never shifts another.  The keys, by layer:

=====================  ==================================  ============================================
layer                  spawn key                           draws
=====================  ==================================  ============================================
planners               ``(i,)`` of ``SeedSequence(s)``     rover i of a call with seed s (:func:`rover_seeds`)
learned.datasets       ``(i, a)``, spawned in two          map i, attempt a: its terrain seed, its goal/start sampler
learned.datasets       ``(SPLIT_STREAM,)``                 the train/test split
compare suites         ``(i,)``                            map i's terrain seed
compare suites         ``(i, GOALS_STREAM)``               map i's goals
compare suites         ``(i, STARTS_STREAM, g, b)``        goal g's starts in band b
compare runner         ``(i, PLANNER_STREAM, g)``          the planner seed of (map i, goal g), the same for every planner
compare results        ``(BOOTSTRAP_STREAM,)``             the bootstrap's resampling
=====================  ==================================  ============================================

Datasets and suites are pinned by these keys: changing one changes every map
or query made from it.  Where a draw hands an int to code that takes one (a
generator's ``seed``, a planner's ``seed``), :func:`int_seed` turns the
stream into it.

Rover i of a call with seed s gets the first 32-bit word of
``np.random.SeedSequence(s).spawn(K)[i].generate_state(1)``.  Spawning K
SeedSequence objects costs microseconds each, more than a rover's own work
for the fast planners, so :func:`rover_seeds` runs the same hash (numpy's
SeedSequence mixing, on uint32 words) over all K spawn keys as arrays.  The
test suite checks it against SeedSequence word for word.
"""

from __future__ import annotations

import numpy as np

#: Spawn-key entries naming the streams of the table above (after the map index where there is one).
GOALS_STREAM = 1
STARTS_STREAM = 2
PLANNER_STREAM = 3
SPLIT_STREAM = 2**32 - 1
BOOTSTRAP_STREAM = 0xB007


def stream(seed: int, *key: int) -> np.random.SeedSequence:
    """The stream ``key`` of ``seed`` (one row of the module's table)."""
    return np.random.SeedSequence(seed, spawn_key=key)


def int_seed(sequence: np.random.SeedSequence, *, wide: bool = False) -> int:
    """An int seed drawn from ``sequence``: its first 32-bit state word, or with ``wide`` its first
    64-bit word halved (63 bits, so that it fits a signed int64 column)."""
    if wide:
        return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(1))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


# Constants of numpy's SeedSequence (bit_generator.pyx), a version of M. E. O'Neill's seed_seq.
_POOL_SIZE = 4
_INIT_A = 0x43B0D7E5
_MULT_A = 0x931E8875
_INIT_B = 0x8B51F9DD
_MULT_B = 0x58F38DED
_MIX_MULT_L = 0xCA01F9DD
_MIX_MULT_R = 0x4973F715
_XSHIFT = np.uint32(16)
_MASK = 0xFFFFFFFF


def _words(value: int) -> list[int]:
    """A non-negative integer as little-endian uint32 words (0 is one word), as SeedSequence reads it."""
    words = [value & _MASK]
    value >>= 32
    while value:
        words.append(value & _MASK)
        value >>= 32
    return words


class _Hash:
    """The running multiplier of SeedSequence's hashmix, shared by every spawn key (it does not depend on the data)."""

    def __init__(self, start: int, multiplier: int) -> None:
        self.constant = start
        self.multiplier = multiplier

    def mix(self, value: np.ndarray) -> np.ndarray:
        value = value ^ np.uint32(self.constant)
        self.constant = (self.constant * self.multiplier) & _MASK
        value = value * np.uint32(self.constant)
        return value ^ (value >> _XSHIFT)


def _combine(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    result = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
    return result ^ (result >> _XSHIFT)


def rover_seeds(seed: int, count: int) -> np.ndarray:
    """(count,) uint32: the seed of each rover of a call with ``seed`` (see the module docstring)."""
    run = _words(int(seed))
    if len(run) < _POOL_SIZE:  # SeedSequence pads the run entropy when there is a spawn key
        run += [0] * (_POOL_SIZE - len(run))
    keys = np.arange(count, dtype=np.uint64)
    if count and int(keys[-1]) > _MASK:
        raise ValueError(f"cannot derive seeds for {count} rovers in one call")
    entropy = [np.full(count, word, dtype=np.uint32) for word in run] + [keys.astype(np.uint32)]
    with np.errstate(over="ignore"):
        hashmix = _Hash(_INIT_A, _MULT_A)
        pool = [hashmix.mix(entropy[i]) for i in range(_POOL_SIZE)]
        for source in range(_POOL_SIZE):
            for target in range(_POOL_SIZE):
                if source != target:
                    pool[target] = _combine(pool[target], hashmix.mix(pool[source]))
        for word in entropy[_POOL_SIZE:]:
            for target in range(_POOL_SIZE):
                pool[target] = _combine(pool[target], hashmix.mix(word))
        state = _Hash(_INIT_B, _MULT_B).mix(pool[0])
    return state
