"""The node's deferred forecasts: served by a thread of their own, or inline."""

from __future__ import annotations

import threading
from collections.abc import Iterator

from attitude_predictor.core.online import (
    Forecast,
    ForecastRequest,
    ImuMeasurement,
    OnlinePredictor,
    PredictorConfig,
)
from attitude_predictor.ros.deferred import STEP_INPUTS, DeferredPublication

T0 = 1_765_000_000_000_000_000


def _request(predictor: OnlinePredictor, k: int) -> ForecastRequest:
    stamp = T0 + k * 10_000_000
    predictor.add_imu(ImuMeasurement(stamp_ns=stamp, rates=(0.01, 0.02, 1.15),
                                     orientation_known=False), now_ns=stamp)
    request = predictor.forecast_request()
    assert request is not None
    return request


def _deferred(predictor: OnlinePredictor, *, threaded: bool,
              published: list[tuple[str, int | None, str]],
              errors: list[BaseException]) -> DeferredPublication:
    def guarded(fn: object, *args: object) -> None:
        try:
            fn(*args)  # type: ignore[operator]
        except Exception as exc:  # (the node's guard counts them)
            errors.append(exc)

    def forecast(f: Forecast, stamp: int | None) -> None:
        published.append(("forecast", stamp, threading.current_thread().name))

    def states(request: ForecastRequest, now_ns: int) -> None:
        published.append(("states", now_ns, threading.current_thread().name))

    return DeferredPublication(predictor.forecaster(), 10, guarded=guarded,
                               publish_forecast=forecast, publish_states=states,
                               take_inputs=lambda _limit: None, threaded=threaded)


def test_the_thread_publishes_each_job_in_order_and_stops() -> None:
    predictor = OnlinePredictor(PredictorConfig())
    published: list[tuple[str, int | None, str]] = []
    errors: list[BaseException] = []
    deferred = _deferred(predictor, threaded=True, published=published, errors=errors)
    assert deferred.threaded
    done = threading.Event()
    requests = [_request(predictor, k) for k in range(3)]
    for k, request in enumerate(requests):
        deferred.submit(request, k)
    deferred.submit_states(requests[-1], 99)
    deferred.run()  # wakes the thread; returns at once
    # the thread serves them; wait on the condition, not on time
    for _ in range(1000):
        if len(published) == 4:
            done.set()
            break
        threading.Event().wait(0.01)
    assert done.is_set(), published
    assert [(kind, stamp) for kind, stamp, _ in published] == [
        ("forecast", 0), ("forecast", 1), ("forecast", 2), ("states", 99)]
    assert {name for _, _, name in published} == {"attitude_predictor_forecasts"}
    deferred.close()
    assert not deferred.threaded and errors == []
    deferred.submit(requests[0], 5)
    deferred.run()  # closed: nothing serves it, nothing fails
    assert len(published) == 4


def test_clear_waits_for_the_running_job_and_drops_the_rest() -> None:
    predictor = OnlinePredictor(PredictorConfig())
    published: list[tuple[str, int | None, str]] = []
    errors: list[BaseException] = []
    started, release = threading.Event(), threading.Event()

    def slow_states(request: ForecastRequest, now_ns: int) -> None:
        started.set()
        release.wait(10.0)
        published.append(("states", now_ns, threading.current_thread().name))

    deferred = _deferred(predictor, threaded=True, published=published, errors=errors)
    deferred._publish_states = slow_states  # a job that runs until released
    request = _request(predictor, 0)
    deferred.submit_states(request, 1)
    deferred.run()
    assert started.wait(10.0)
    deferred.submit(request, 2)  # waits behind the running job
    clearing = threading.Thread(target=deferred.clear)
    clearing.start()
    clearing.join(0.2)
    assert clearing.is_alive()  # clear waits for the job that runs
    release.set()
    clearing.join(10.0)
    assert not clearing.is_alive()
    deferred.close()
    assert [(kind, stamp) for kind, stamp, _ in published] == [("states", 1)]
    assert errors == []


def test_inline_jobs_run_on_the_callers_thread() -> None:
    predictor = OnlinePredictor(PredictorConfig())
    published: list[tuple[str, int | None, str]] = []
    errors: list[BaseException] = []
    deferred = _deferred(predictor, threaded=False, published=published, errors=errors)
    deferred.submit(_request(predictor, 0), 7)
    deferred.run()
    assert published == [("forecast", 7, threading.current_thread().name)]
    assert errors == []


def test_inline_jobs_take_the_inputs_between_their_steps() -> None:
    """A job's steps (its callbacks' ``yield``s): inline, the measurements queued
    meanwhile are taken between them (and between jobs); a failing step ends its job,
    counted, and the next job runs."""
    predictor = OnlinePredictor(PredictorConfig())
    events: list[str] = []
    errors: list[BaseException] = []

    def guarded(fn: object, *args: object) -> None:
        try:
            fn(*args)  # type: ignore[operator]
        except Exception as exc:
            errors.append(exc)

    def forecast(f: Forecast, stamp: int | None) -> Iterator[None]:
        events.append(f"forecast {stamp}")
        yield
        events.append(f"spin {stamp}")

    def states(request: ForecastRequest, now_ns: int) -> Iterator[None]:
        events.append(f"states computed {now_ns}")
        yield
        events.append(f"attitude {now_ns}")
        if now_ns == 13:
            raise RuntimeError("a failing publish")
        yield
        events.append(f"odometry {now_ns}")

    deferred = DeferredPublication(predictor.forecaster(), 10, guarded=guarded,
                                   publish_forecast=forecast, publish_states=states,
                                   take_inputs=lambda limit: events.append(f"inputs {limit}"))
    request = _request(predictor, 0)
    deferred.submit(request, 7)
    deferred.submit_states(request, 11)
    deferred.run()
    # the forecast: computed, inputs, published, inputs, spin; inputs before the next job
    # (between steps a few messages at most, STEP_INPUTS; between jobs the input's bound)
    step, between = f"inputs {STEP_INPUTS}", "inputs None"
    assert events == [step, "forecast 7", step, "spin 7", between,
                      "states computed 11", step, "attitude 11", step, "odometry 11"]
    events.clear()
    deferred.submit_states(request, 13)
    deferred.submit_states(_request(predictor, 1), 17)  # replaces the older states
    deferred.submit(request, 19)
    deferred.run(take_inputs=False)  # (a timer on sim time: no input taken)
    assert events == ["states computed 17", "attitude 17", "odometry 17", "forecast 19",
                      "spin 19"]
    events.clear()
    deferred.submit_states(request, 13)
    deferred.submit(request, 23)
    deferred.run(take_inputs=False)
    assert events == ["states computed 13", "attitude 13", "forecast 23", "spin 23"]
    assert [str(e) for e in errors] == ["a failing publish"]
