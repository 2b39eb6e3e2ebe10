"""Counters of the on-line predictor: acceptances, rejections, resets, losses, dropouts.

**Losses**: messages that never arrived, counted three ways that overlap (each sees the
same missing messages its own way), so ``lost`` is the largest of them:

* ``lost_gaps`` (IMU): the running median of the spacing of IMU stamps (the last
  :data:`PERIOD_WINDOW` intervals between successive in-order stamps in the body or IMU
  frame, accepted or rejected for their values: those arrived; intervals below half the
  median, or before it is known below half the mean interval, are a late sender's
  catch-up burst: summed until they reach half of it, so that a burst does not shrink
  the median). Once :data:`PERIOD_MIN_INTERVALS` intervals are known, an interval
  longer than :data:`GAP_FACTOR` times the median is a gap, unless it is longer than
  ``stale_warn_after``: that is a dropout (``dropouts``, one per pause, reported by the
  staleness status), not a loss. A gap is counted once the stamps are back on the
  sender's grid: from the gap on, the intervals are summed until their sum is within
  :data:`GRID_TOLERANCE` of a whole number of median periods at a regular interval
  (within :data:`GRID_TOLERANCE` of one period; at least one interval after the gap, at
  most :data:`GAP_WINDOW` intervals), and ``round(sum / median)`` slots less the
  intervals summed are lost (none below 0). A late message (a sender that stamps when
  it sends, as many drivers do: late by more than half a period now and then, and then
  its queued messages in a burst) makes a long interval and then short ones, its slots
  all taken: no loss; a message really missing leaves a slot empty, ``round(gap /
  median) - 1`` of them for a gap followed by regular intervals, as alone. A gap not
  yet counted at a dropout or a reset is counted as it stands (a single gap: at least
  1). A time jump (reset) forgets the spacing (a restarted sender may run at another
  rate). The median is the spacing of what arrives: a receiver so far behind that it
  never takes two consecutive messages undercounts. Stamps are integer ns.
* ``lost_sequence``: jumps in the publisher's sequence numbers (the node's message info;
  exact while one publisher sends), given with :meth:`Monitor.note_lost`;
* ``lost_qos``: the middleware's message-lost events, given the same way.

**Resets** by reason (:data:`RESET_REASONS`): ``time_jump`` (a confirmed jump back),
``gap`` (a measurement too far after the last epoch to bridge within the work bound).
"""

from __future__ import annotations

import bisect
import threading
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from attitude_predictor.core.online.intake import IMU, INPUTS, REASONS, seconds_to_ns

__all__ = ["GAP_FACTOR", "GAP_WINDOW", "GRID_TOLERANCE", "PERIOD_MIN_INTERVALS",
           "PERIOD_WINDOW", "RESET_GAP", "RESET_REASONS", "RESET_TIME_JUMP", "Counters",
           "InputCounters", "Monitor"]

# Stamp-gap loss counting: an IMU interval above GAP_FACTOR x the running median of the
# last PERIOD_WINDOW intervals is a gap (once PERIOD_MIN_INTERVALS are known). 1.5 sits
# halfway between one period (nothing lost) and two (one lost): jitter up to +-50 % of a
# period is not a loss.
GAP_FACTOR = 1.5
# A gap is counted when the stamps summed from it are within GRID_TOLERANCE periods of a
# whole number of periods (the sender's grid) at a regular interval (within
# GRID_TOLERANCE of one period: not within a late sender's burst of catch-up messages),
# or after GAP_WINDOW intervals.
GRID_TOLERANCE = 0.25
GAP_WINDOW = 128
PERIOD_WINDOW = 32
PERIOD_MIN_INTERVALS = 8
RESET_TIME_JUMP = "time_jump"
RESET_GAP = "gap"
RESET_REASONS = (RESET_TIME_JUMP, RESET_GAP)


@dataclass(frozen=True)
class InputCounters:
    """Messages of one input: accepted, rejected by reason (only reasons seen), and lost.

    ``count`` is what arrived (accepted + rejected + duplicates). Losses never arrived
    (module doc); ``dropouts`` are pauses longer than ``stale_warn_after``;
    ``duplicates``: identical repeats of a kept command (one command by two routes).
    """

    accepted: int
    rejected: Mapping[str, int]
    lost_gaps: int = 0
    lost_qos: int = 0
    dropouts: int = 0
    lost_sequence: int = 0
    duplicates: int = 0

    @property
    def count(self) -> int:
        return self.accepted + sum(self.rejected.values()) + self.duplicates

    @property
    def lost(self) -> int:
        """Best estimate of the messages lost: the counts overlap, the largest one."""
        return max(self.lost_gaps, self.lost_qos, self.lost_sequence)


@dataclass(frozen=True)
class Counters:
    """A snapshot of every counter (cumulative over resets and re-initialisations).

    ``resets`` is the total of ``resets_by_reason``; ``work_limited``: forecasts whose
    rectify interval was lengthened to stay within ``max_propagation_segments``.
    """

    inputs: Mapping[str, InputCounters]
    resets: int
    reinitialisations: int
    propagation_failures: int
    renormalized: int
    history_truncated: int
    forecasts: int
    resets_by_reason: Mapping[str, int] = field(default_factory=dict)
    work_limited: int = 0

    @property
    def accepted(self) -> int:
        return sum(c.accepted for c in self.inputs.values())

    @property
    def lost(self) -> int:
        """Messages lost (best estimate, see :attr:`InputCounters.lost`), all inputs."""
        return sum(c.lost for c in self.inputs.values())

    @property
    def lost_gaps(self) -> int:
        return sum(c.lost_gaps for c in self.inputs.values())

    @property
    def lost_qos(self) -> int:
        return sum(c.lost_qos for c in self.inputs.values())

    @property
    def lost_sequence(self) -> int:
        return sum(c.lost_sequence for c in self.inputs.values())

    @property
    def dropouts(self) -> int:
        return sum(c.dropouts for c in self.inputs.values())

    @property
    def duplicates(self) -> int:
        return sum(c.duplicates for c in self.inputs.values())

    @property
    def rejected(self) -> dict[str, int]:
        """Rejections by reason, summed over inputs, every reason present (0 if none)."""
        out = dict.fromkeys(REASONS, 0)
        for c in self.inputs.values():
            for reason, n in c.rejected.items():
                out[reason] = out.get(reason, 0) + n
        return out


class Monitor:
    """The mutable counters and the IMU spacing (module doc)."""

    def __init__(self) -> None:
        self.accepted = dict.fromkeys(INPUTS, 0)
        self.rejected: dict[str, dict[str, int]] = {name: {} for name in INPUTS}
        self.duplicates = dict.fromkeys(INPUTS, 0)
        self.resets = dict.fromkeys(RESET_REASONS, 0)
        self.reinitialisations = 0
        self.renormalized = 0
        self.forecasts = 0
        self.propagation_failures = 0
        self.last_failure: str | None = None
        self.work_limited = 0
        self.history_truncated = 0
        self._lost_gaps = dict.fromkeys(INPUTS, 0)
        self._lost_qos = dict.fromkeys(INPUTS, 0)
        self._lost_sequence = dict.fromkeys(INPUTS, 0)
        self._dropouts = dict.fromkeys(INPUTS, 0)
        self._intervals: deque[int] = deque(maxlen=PERIOD_WINDOW)
        self._ordered: list[int] = []  # the same intervals, ascending (their median)
        self._period_ns: float | None = None
        self._seen_ns: int | None = None
        # a gap not yet counted: (intervals summed from it, their number, the median then)
        self._gap: tuple[int, int, float] | None = None
        self._short = 0  # ns of short intervals not yet in the spacing (module doc)
        # the stream's intervals until its period is known: their sum and number
        self._total_ns = 0
        self._total_count = 0
        # the counters a forecaster in another thread (the node's) adds to as well
        self._shared = threading.Lock()

    def count_forecast(self) -> None:
        """One forecast made (from any thread)."""
        with self._shared:
            self.forecasts += 1

    def note_failure(self, message: str) -> None:
        """A propagation failed (from any thread): counted, ``message`` kept as the last."""
        with self._shared:
            self.propagation_failures += 1
            self.last_failure = message

    def reject(self, name: str, reason: str) -> None:
        counts = self.rejected[name]
        counts[reason] = counts.get(reason, 0) + 1

    @property
    def imu_period(self) -> float | None:
        """Running median spacing of IMU stamps, s (None until enough are known)."""
        return None if self._period_ns is None else self._period_ns / 1e9

    def forget_spacing(self, restart_ns: int | None = None) -> None:
        """Forget the IMU spacing (a gap not yet counted is counted alone); the new
        stream starts at ``restart_ns`` if given."""
        self._count_gap()
        self._intervals.clear()
        self._ordered.clear()
        self._short = self._total_ns = self._total_count = 0
        self._period_ns = None
        self._seen_ns = restart_ns

    def track_spacing(self, stamp_ns: int, *, stale_warn_after: float) -> None:
        """Stamp-gap loss counting on one IMU message of the stream (module doc)."""
        last = self._seen_ns
        if last is not None and stamp_ns <= last:
            return  # duplicate, out of order, or from before a time jump
        self._seen_ns = stamp_ns
        if last is None:
            return
        interval = stamp_ns - last
        period = self._period_ns
        gap = self._gap
        if period is not None and interval > seconds_to_ns(stale_warn_after) and (
                interval > GAP_FACTOR * period):
            self._count_gap()
            self._dropouts[IMU] += 1
            self._short = 0
            return  # a pause is not the sender's period
        if gap is not None:
            total, count, median = gap[0] + interval, gap[1] + 1, gap[2]
            self._gap = (total, count, median)
            slots = total / median
            regular = abs(interval / median - 1.0) <= GRID_TOLERANCE
            on_grid = abs(slots - round(slots)) <= GRID_TOLERANCE
            if (regular and on_grid) or count >= GAP_WINDOW:
                self._count_gap()  # back on the sender's grid
        elif period is not None and interval > GAP_FACTOR * period:
            self._gap = (interval, 1, period)  # counted once back on the grid
        # the spacing: an interval below half the period (a catch-up burst) is summed
        # with the ones after it until they reach half a period (before the period is
        # known: half the mean interval so far, which a burst does not shrink)
        if period is None:
            self._total_ns += interval
            self._total_count += 1
        spacing = self._short + interval
        reference = period if period is not None else self._total_ns / self._total_count
        if spacing < 0.5 * reference:
            self._short = spacing
            return
        self._short = 0
        intervals, ordered = self._intervals, self._ordered
        if len(intervals) == intervals.maxlen:  # the oldest leaves the window
            del ordered[bisect.bisect_left(ordered, intervals[0])]
        intervals.append(spacing)
        bisect.insort(ordered, spacing)
        if len(ordered) >= PERIOD_MIN_INTERVALS:
            self._period_ns = float(_median(ordered))

    def _count_gap(self) -> None:
        """Count the gap waiting, if any (module doc)."""
        gap = self._gap
        if gap is None:
            return
        self._gap = None
        total, count, median = gap
        missing = round(total / median) - count
        self._lost_gaps[IMU] += max(1, missing) if count == 1 else max(0, missing)

    def note_lost(self, count: int, *, source: str = IMU,
                  kind: Literal["qos", "sequence"] = "qos") -> None:
        """Add ``count`` messages of input ``source`` that never arrived (ignored unless a
        positive integer for a known input and kind)."""
        counts = {"qos": self._lost_qos, "sequence": self._lost_sequence}.get(kind)
        if (counts is None or source not in counts or isinstance(count, bool)
                or not isinstance(count, (int, np.integer))):
            return
        if count > 0:
            counts[source] += int(count)

    def snapshot(self) -> Counters:
        return Counters(
            inputs={name: InputCounters(self.accepted[name], dict(self.rejected[name]),
                                        lost_gaps=self._lost_gaps[name],
                                        lost_qos=self._lost_qos[name],
                                        dropouts=self._dropouts[name],
                                        lost_sequence=self._lost_sequence[name],
                                        duplicates=self.duplicates[name])
                    for name in INPUTS},
            resets=sum(self.resets.values()), reinitialisations=self.reinitialisations,
            propagation_failures=self.propagation_failures, renormalized=self.renormalized,
            history_truncated=self.history_truncated, forecasts=self.forecasts,
            resets_by_reason=dict(self.resets), work_limited=self.work_limited)


def _median(ordered: list[int]) -> float:
    """The median of ascending numbers, as :func:`statistics.median` computes it (the
    mean of the middle two of an even count), without sorting them again."""
    middle = len(ordered) // 2
    if len(ordered) % 2:
        return ordered[middle]
    return (ordered[middle - 1] + ordered[middle]) / 2
