"""The node's deferred forecasts: served by a thread of their own, or inline."""

from __future__ import annotations

import threading

from attitude_predictor.core.online import (
    Forecast,
    ForecastRequest,
    ImuMeasurement,
    OnlinePredictor,
    PredictorConfig,
)
from attitude_predictor.ros.deferred import DeferredPublication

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
                               take_inputs=lambda: None, threaded=threaded)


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
