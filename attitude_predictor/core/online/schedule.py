"""The torque schedule and the rectification history a late command re-propagates.

**Schedule** (:class:`TorqueSchedule`): a command holds from its stamp (integer ns) until
the next one (zero before the first). A future stamp is a planned manoeuvre, kept and
used by every forecast that reaches it (up to ``max_command_lead`` ahead of now). An
identical repeat (same stamp, same torque) changes nothing and is counted as a
``duplicate`` (not accepted again: a command that arrives by two routes counts once); a
different torque at an existing stamp replaces it. At most ``max_commands`` are kept
(``queue_full``), and at most ``max_propagation_segments`` within one
``forecast_horizon`` of any command (``queue_full``: each command splits a forecast's
segment, so this bounds a forecast's work).

**Late commands**: a command stamped up to ``max_command_latency`` before now rewinds
to the latest kept rectification at or before it and re-applies the later measurements
(only those whose attitude was continued from the prediction change, every one with the
weighted update). The re-propagation redoes at most ``max_propagation_segments``
rectifications (the newest ones; the older ones keep their attitude: counted in
``history_truncated``, as a command older than anything kept is).

**Late joiners** (``TorqueCommand.late_joiner``: delivered by transient-local
durability to a node that started after it was published): a late joiner older than
``now - max_command_latency`` is still accepted when it is the command in effect now
(the latest stamped at or before now among those kept and this one). It holds from its
stamp but is applied from the current epoch onward: nothing before what the history
keeps is re-propagated. Older late joiners that are not in effect are
``stale_command`` like any other.

**History** (:class:`History`): the rectifications a late command can reach
(``max_command_latency + future_tolerance`` behind the last stamp, at most
``history_limit``); the schedule keeps the command in effect at the oldest of them and
everything after.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.online.intake import NS, seconds_to_ns
from attitude_predictor.core.online.monitor import Monitor
from attitude_predictor.core.online.update import Rectification

__all__ = ["History", "TorqueSchedule"]

FloatArray = NDArray[np.float64]
_ZERO = np.zeros(3)


class TorqueSchedule:
    """Torque commands sorted by stamp (integer ns)."""

    def __init__(self) -> None:
        self._stamps: list[int] = []
        self._torques: list[FloatArray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def clear(self) -> None:
        self._stamps, self._torques = [], []

    def torque_at(self, t_ns: int) -> FloatArray:
        """The torque in effect at ``t_ns`` (zero before the first command)."""
        i = bisect.bisect_right(self._stamps, t_ns) - 1
        return self._torques[i] if i >= 0 else _ZERO

    def in_effect_stamp(self, t_ns: int) -> int | None:
        """Stamp of the command in effect at ``t_ns`` (None: none yet)."""
        i = bisect.bisect_right(self._stamps, t_ns) - 1
        return self._stamps[i] if i >= 0 else None

    def relative(self, epoch_ns: int, span_s: float) -> list[tuple[float, FloatArray]]:
        """Commands as offsets (s) from ``epoch_ns`` over ``[0, span_s]``: the one in effect
        at 0, then the switches."""
        schedule = [(0.0, self.torque_at(epoch_ns))]
        start = bisect.bisect_right(self._stamps, epoch_ns)
        stop = bisect.bisect_right(self._stamps, epoch_ns + seconds_to_ns(span_s))
        schedule.extend(((self._stamps[k] - epoch_ns) / NS, self._torques[k])
                        for k in range(start, stop))
        return schedule

    def find(self, stamp_ns: int) -> FloatArray | None:
        """The torque kept at exactly ``stamp_ns`` (None: no command there)."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if i < len(self._stamps) and self._stamps[i] == stamp_ns:
            return self._torques[i]
        return None

    def density(self, stamp_ns: int, span_ns: int) -> int:
        """Commands kept within ``span_ns`` of ``stamp_ns`` (either side, exclusive)."""
        lo = bisect.bisect_right(self._stamps, stamp_ns - span_ns)
        hi = bisect.bisect_left(self._stamps, stamp_ns + span_ns)
        return hi - lo

    def late_joiner(self, stamp_ns: int, now_ns: int, late_joiner: bool,
                    config: PredictorConfig) -> bool | None:
        """The latency rule (module doc): False for a command within
        ``max_command_latency`` of now, True for an older late joiner in effect now,
        None for a stale command."""
        if now_ns - stamp_ns <= seconds_to_ns(config.max_command_latency):
            return False
        in_effect = self.in_effect_stamp(now_ns)
        if late_joiner is True and (in_effect is None or stamp_ns >= in_effect):
            return True
        return None

    def full(self, stamp_ns: int, config: PredictorConfig) -> str | None:
        """Why a new command at ``stamp_ns`` cannot be kept (``queue_full``), or None."""
        if len(self) >= config.max_commands:
            return f"{config.max_commands} commands kept"
        bound = config.max_propagation_segments
        if self.density(stamp_ns, seconds_to_ns(config.forecast_horizon)) >= bound:
            return (f"{bound} commands within forecast_horizon {config.forecast_horizon:g} s "
                    "of this one (max_propagation_segments)")
        return None

    def put(self, stamp_ns: int, torque: FloatArray) -> None:
        """Insert, or replace the torque at an existing stamp."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if i < len(self._stamps) and self._stamps[i] == stamp_ns:
            self._torques[i] = torque
            return
        self._stamps.insert(i, stamp_ns)
        self._torques.insert(i, torque)

    def drop_before(self, t_ns: int) -> None:
        """Forget the commands no longer needed at or after ``t_ns`` (keeps the one in
        effect at ``t_ns``)."""
        keep_from = bisect.bisect_right(self._stamps, t_ns) - 1
        if keep_from > 0:
            del self._stamps[:keep_from]
            del self._torques[:keep_from]


class History:
    """The kept rectifications, oldest first (see the module doc)."""

    def __init__(self, monitor: Monitor) -> None:
        self.entries: list[Rectification] = []
        self.pruned = False  # older rectifications were dropped
        self._monitor = monitor  # history_truncated: re-propagations cut short

    def __len__(self) -> int:
        return len(self.entries)

    def __bool__(self) -> bool:
        return bool(self.entries)

    @property
    def last(self) -> Rectification | None:
        return self.entries[-1] if self.entries else None

    def clear(self) -> None:
        self.entries = []
        self.pruned = False

    def append(self, entry: Rectification, config: PredictorConfig,
               schedule: TorqueSchedule) -> None:
        self.entries.append(entry)
        self.prune(config, schedule)

    def prune(self, config: PredictorConfig, schedule: TorqueSchedule) -> None:
        entries = self.entries
        if not entries:  # nothing tells which commands a first measurement will need
            return
        reach = entries[-1].stamp_ns - seconds_to_ns(
            config.max_command_latency + config.future_tolerance)
        # keep the latest rectification at or before `reach`, and everything after
        drop = bisect.bisect_right([e.stamp_ns for e in entries], reach) - 1
        drop = max(drop, len(entries) - config.history_limit)
        if drop > 0:
            del entries[:drop]
            self.pruned = True
        schedule.drop_before(entries[0].stamp_ns)

    def repropagate_after(
        self, stamp_ns: int, *, budget: int, weighted: bool,
        redo: Callable[[Rectification, Rectification], Rectification | None],
    ) -> int:
        """Recompute the rectifications after ``stamp_ns`` whose attitude was predicted
        (all of them when ``weighted``), at most ``budget`` of them (the newest)."""
        entries = self.entries
        if not entries or stamp_ns >= entries[-1].stamp_ns:
            return 0
        j = bisect.bisect_right([e.stamp_ns for e in entries], stamp_ns)
        if j == 0:  # older than anything kept: recompute from the oldest kept state
            if self.pruned:  # (only a loss if older rectifications were dropped)
                self._monitor.history_truncated += 1
            j = 1
        todo = [k for k in range(j, len(entries))
                if weighted or entries[k].measured_q is None]
        if len(todo) > budget:
            self._monitor.history_truncated += 1
            todo = todo[-budget:]
        count = 0
        for k in todo:
            redone = redo(entries[k], entries[k - 1])
            if redone is None:  # keep the old attitude; counted in propagation_failures
                continue
            entries[k] = redone
            count += 1
        return count
