"""Cheap checks of small arrays, in plain floats: a few numpy calls on a handful of
numbers cost more than the numbers themselves (measured on the per-measurement path)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["SHORT", "all_finite", "largest_asymmetry"]

# arrays of at most this many numbers in all are checked in plain floats
SHORT = 64


def all_finite(arrays: Sequence[NDArray[np.float64]]) -> bool:
    """Whether every number of ``arrays`` is finite (plain floats for a few numbers, one
    numpy reduction for more)."""
    if sum(a.size for a in arrays) <= SHORT:
        return all(map(math.isfinite, itertools.chain.from_iterable(
            a.ravel().tolist() for a in arrays)))
    return bool(np.isfinite(np.concatenate([a.reshape(-1) for a in arrays])).all())


def largest_asymmetry(entries: Sequence[float]) -> float:
    """The largest ``|m - m^T|`` of a 3x3 matrix given by its 9 row-major entries (its
    diagonal is zero)."""
    return max(abs(entries[1] - entries[3]), abs(entries[2] - entries[6]),
               abs(entries[5] - entries[7]))
