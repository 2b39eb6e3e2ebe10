"""The IMU spacing of :class:`~attitude_predictor.core.online.monitor.Monitor`."""

from __future__ import annotations

import random
import statistics

import pytest

from attitude_predictor.core.online import monitor as mon
from attitude_predictor.core.online.intake import IMU


@pytest.mark.parametrize("seed", range(5))
def test_the_period_is_the_median_of_the_last_window_of_intervals(seed: int) -> None:
    """A jittered stream whose rate drifts from 1 kHz to 0.8 kHz (every interval within
    25 % of the one before: no gap, no catch-up burst), much longer than the window:
    after each message the period is the median of the last ``PERIOD_WINDOW`` intervals
    exactly as ``statistics.median`` gives it (the mean of the middle two of an even
    count), once ``PERIOD_MIN_INTERVALS`` are known; repeated intervals (an IMU's clock
    ticks) included. The drift makes the window's median differ from the stream's."""
    rng = random.Random(seed)
    monitor = mon.Monitor()
    stamp = 1_700_000_000 * 10**9
    intervals: list[int] = []
    monitor.track_spacing(stamp, stale_warn_after=1.0)
    count = 4 * mon.PERIOD_WINDOW + 7
    for k in range(count):
        nominal = 1_000_000 + 250_000 * k // count
        interval = (intervals[-1] if intervals and rng.random() < 0.1
                    else nominal + rng.randint(-100_000, 100_000))
        stamp += interval
        intervals.append(interval)
        monitor.track_spacing(stamp, stale_warn_after=1.0)
        window = intervals[-mon.PERIOD_WINDOW:]
        if len(window) < mon.PERIOD_MIN_INTERVALS:
            assert monitor.imu_period is None
        else:
            assert monitor.imu_period == float(statistics.median(window)) / 1e9
    assert monitor.snapshot().inputs[IMU].lost_gaps == 0
