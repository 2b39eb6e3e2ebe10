"""The scoring functions: interpolation of the reference and of forecasts, the spin axis
recovered from a published forecast, the summary, and the progress bar's terminal rule."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from attitude_predictor.bag.replay import Progress, parse_horizons
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.evaluation.scoring import (
    ForecastRecord,
    Reference,
    Scorer,
    interpolate_reference,
    sample_forecast,
    spin_axis_from_forecast,
)

SPIN = 0.7  # rad/s about z: q(t) = (0, 0, sin(SPIN t / 2), cos(SPIN t / 2))


def _spin(t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.zeros_like(t), np.zeros_like(t), np.sin(SPIN * t / 2),
                            np.cos(SPIN * t / 2)])


def _reference(times: np.ndarray) -> Reference:
    omega = np.column_stack([np.sin(times), np.cos(times), np.full_like(times, SPIN)])
    return Reference.from_samples(times, omega, _spin(times))


@pytest.mark.parametrize("t", [0.0, 0.05, 0.37, 1.0, 1.999, 2.0])
def test_reference_interpolation_is_slerp_and_linear(t: float) -> None:
    ref = _reference(np.linspace(0.0, 2.0, 21))
    usable, w, q = interpolate_reference(ref, [t])
    assert usable[0] and q is not None
    # a constant-rate rotation is exactly a slerp between its samples
    assert float(quat.angle_between(_spin(np.array([t]))[0], q[0])) < 1e-12
    assert w[0, 2] == pytest.approx(SPIN, abs=1e-15)
    # linear interpolation of sin: error <= h^2 / 8 max|sin''| with h = 0.1
    assert abs(w[0, 0] - math.sin(t)) <= 0.1 ** 2 / 8 + 1e-15


def test_reference_outside_span_or_in_a_gap_is_not_used() -> None:
    times = np.array([0.0, 0.1, 0.2, 0.3, 5.0, 5.1, 5.2])
    usable, w, _ = interpolate_reference(_reference(times), [-0.01, 0.15, 2.0, 5.0, 5.25])
    assert usable.tolist() == [False, True, False, True, False]
    assert np.all(np.isnan(w[~usable]))


def _record(step: float, epoch: float = 10.0) -> ForecastRecord:
    times = np.arange(0.0, 10.0 + step / 2, step)
    omega = np.column_stack([0.01 * times, -0.02 * times, SPIN + 0.001 * times])
    return ForecastRecord(epoch=epoch, times=times, quaternion=_spin(times), omega=omega,
                          spin_rate=omega[:, 2], spin_axis=np.array([0.0, 0.0, 1.0]))


@pytest.mark.parametrize(("step", "horizon"), [(0.1, 1.0), (0.1, 10.0), (0.3, 1.0),
                                               (0.3, 0.45)])
def test_forecast_sampled_on_and_between_points(step: float, horizon: float) -> None:
    sample = sample_forecast(_record(step), horizon)
    assert sample is not None
    q, w, s = sample
    assert float(quat.angle_between(_spin(np.array([horizon]))[0], q)) < 1e-12
    assert w == pytest.approx([0.01 * horizon, -0.02 * horizon, SPIN + 0.001 * horizon],
                              abs=1e-14)
    assert s == pytest.approx(SPIN + 0.001 * horizon, abs=1e-14)


def test_forecast_beyond_its_last_point_is_not_sampled() -> None:
    assert sample_forecast(_record(0.1), 10.5) is None


@pytest.mark.parametrize("inertia", [(100.0, 150.0, 185.42), (1500.0, 1700.0, 1100.0),
                                     (120.0, 5.0, 3.0, 5.0, 150.0, 2.0, 3.0, 2.0, 185.0)])
@pytest.mark.parametrize("index", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_spin_axis_recovered_from_rates_and_spin_rate(inertia: tuple[float, ...], index: int,
                                                      sign: float) -> None:
    body = RigidBody.from_inertia(inertia)
    axis = sign * body.axes[:, index]
    rng = np.random.default_rng(index)
    omega = 1.2 * axis + 0.05 * rng.standard_normal((30, 3))  # spin plus nutation
    found = spin_axis_from_forecast(body.axes, omega, omega @ axis)
    np.testing.assert_array_equal(found, axis)


def test_scorer_summary_and_missing_attitude() -> None:
    ref_times = np.linspace(0.0, 30.0, 301)
    record = _record(0.1, epoch=5.0)
    ref = Reference.from_samples(ref_times, np.column_stack([
        0.01 * (ref_times - 5.0) + 1e-3, -0.02 * (ref_times - 5.0),
        SPIN + 0.001 * (ref_times - 5.0)]), _spin(ref_times - 5.0))
    scorer = Scorer([1.0, 10.0])
    scorer.add(record)
    rows = [s.summary() for s in scorer.score(ref)]
    assert [r["samples"] for r in rows] == [1, 1]
    for row in rows:
        assert row["rate_error_rms_rad_s"] == pytest.approx(1e-3, abs=1e-12)
        assert row["attitude_error_max_rad"] == pytest.approx(0.0, abs=1e-12)
        assert row["spin_rate_error_max_rad_s"] == pytest.approx(0.0, abs=1e-12)
    rates_only = Reference.from_samples(ref.times, ref.omega, None)
    for row in (s.summary() for s in scorer.score(rates_only)):
        assert row["attitude_error_rms_rad"] is None and row["attitude_error_max_rad"] is None
        assert row["rate_error_max_rad_s"] == pytest.approx(1e-3, abs=1e-12)
    empty = Scorer([1.0]).score(ref)[0].summary()
    assert empty["samples"] == 0 and empty["rate_error_rms_rad_s"] is None


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize(("stream", "shown"), [(io.StringIO(), False), (_Terminal(), True)])
def test_progress_only_on_a_terminal(stream: io.StringIO, shown: bool) -> None:
    bar = Progress(10, label="replay", stream=stream)
    for i in range(11):
        bar.update(i)
    bar.close()
    text = stream.getvalue()
    assert ("100.0% 10/10" in text) is shown
    assert (text == "") is not shown


@pytest.mark.parametrize(("text", "expected"), [("1,10,60", [1.0, 10.0, 60.0]),
                                                ("60, 1 ,10,10", [1.0, 10.0, 60.0]),
                                                ("0.5", [0.5])])
def test_parse_horizons(text: str, expected: list[float]) -> None:
    assert parse_horizons(text) == expected


@pytest.mark.parametrize("text", ["", "1,x", "0", "-1", "inf", "nan"])
def test_parse_horizons_refuses(text: str) -> None:
    with pytest.raises(ValueError, match="--horizons"):
        parse_horizons(text)
