"""Replay of a bag stamped at Unix time: every measurement at exactly ``forecast_rate``
gives a forecast, and each one is scored (integer-ns stamps all the way)."""

from __future__ import annotations

from pathlib import Path

from attitude_predictor.bag.record import RecordSettings, record_bag
from attitude_predictor.bag.replay import (
    build_config,
    open_bag,
    replay_offline,
    select_topics,
)
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.core.simulation import ImuNoise


def test_a_unix_time_bag_at_forecast_rate_scores_a_forecast_per_measurement(
        tmp_path: Path, geos: Scenario) -> None:
    # 10 Hz = the default forecast_rate; stamps near 1.7e9 s (the recorder computes them
    # in float seconds: their spacing wanders by ~0.1 us around 0.1 s)
    settings = RecordSettings(imu_rate=10.0, truth_rate=10.0, start_time=1.7e9,
                              noise=ImuNoise(angular_velocity_stddev=0.0,
                                             orientation_stddev=0.0))
    bag = tmp_path / "unix"
    record_bag(bag, geos, duration=12.0, settings=settings)
    with open_bag(bag) as source:
        topics = select_topics(source.topics)
        config = build_config(params=None, inertia=None, bag_custom=source.custom,
                              horizons=[1.0])
        assert config.forecast_rate == 10.0
        result = replay_offline(source, topics, config, horizons=[1.0], keep_records=True)
    accepted = result.messages[topics.imu]["accepted"]
    assert accepted == result.messages[topics.imu]["count"] >= 120
    assert len(result.records) == accepted  # one forecast per measurement
    assert len({r.epoch for r in result.records}) == accepted
