"""Dispersion runs on a local Dask cluster of worker processes (127.0.0.1 only):
bit-identical outcomes whatever the workers and chunking, no sample lost when a
worker process is killed mid-run (its chunks recomputed and counted), the report."""

from __future__ import annotations

import json
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.dispersion.chunk import compiled_threads, run_chunk
from attitude_predictor.dispersion.outcomes import OUTCOMES
from attitude_predictor.dispersion.report import PERCENTILES, wilson_interval, write_report
from attitude_predictor.dispersion.run import local_cluster, plan, run_dispersion
from attitude_predictor.resources import config_path

distributed = pytest.importorskip("distributed")

SAMPLES = 48


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    with local_cluster(2) as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def scenario() -> Any:
    return load_scenario(config_path("scenarios/hipparcos_dispersion.yaml"))


@pytest.fixture(scope="module")
def serial(scenario: Any) -> dict[str, np.ndarray]:
    """All samples in this process, one chunk: the one-worker answer."""
    tasks, _, _ = plan(scenario, method="perturbation", seed=11, samples=SAMPLES,
                       chunk_size=SAMPLES)
    (task,) = tasks
    return run_chunk(task).outcomes


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    for name in OUTCOMES:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.fixture(scope="module")
def chunked(client: Any, scenario: Any) -> Any:
    """The cluster run: 2 worker processes, chunks of 20 (and a last one of 8)."""
    return run_dispersion(scenario, client=client, samples=SAMPLES, seed=11, chunk_size=20)


def test_same_seed_same_bits_any_workers_and_chunking(chunked: Any,
                                                      serial: dict[str, np.ndarray]) -> None:
    assert chunked.workers == 2 and chunked.chunks == 3 and chunked.recomputed_chunks == 0
    assert np.array_equal(chunked.inputs["index"], np.arange(SAMPLES))
    _same(chunked.outcomes, serial)


def test_report_files_and_keys(chunked: Any, tmp_path: Any) -> None:
    run = chunked
    report = write_report(run, tmp_path, main_outcome="spin_rate_end_rad_s")
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk == json.loads(json.dumps(report))
    for key in ("scenario", "samples", "seed", "workers", "method", "samples_per_s",
                "fallbacks", "rejected_draws", "recomputed_chunks", "outcomes",
                "limit_crossing"):
        assert key in on_disk, key
    assert set(on_disk["outcomes"]) == set(OUTCOMES)
    for name in OUTCOMES[:-1]:
        assert list(on_disk["outcomes"][name]["percentiles"]) == list(PERCENTILES)
        assert on_disk["outcomes"][name]["mean"] is not None
    crossed = int(np.isfinite(run.outcomes["limit_crossing_time_s"]).sum())
    lc = on_disk["limit_crossing"]
    assert lc["probability"] == crossed / SAMPLES
    assert (lc["ci_low"], lc["ci_high"]) == pytest.approx(wilson_interval(crossed, SAMPLES))
    assert on_disk["fallbacks"] == 0  # eps ~ 0.05: inside validity
    data = np.load(tmp_path / "samples.npz")
    for key in (*OUTCOMES, "omega0", "q0", "inertia", "schedule_torque", "method_used"):
        assert data[key].shape[0] == SAMPLES, key
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == sorted([*(f"hist_{o}.png" for o in OUTCOMES),
                           "scatter_spin_rate_end_rad_s.png"])
    # the spin rate at the end follows the initial spin rate and the axial torque
    assert "omega0_z_rad_s" in report["rank_correlations"]


# The killed-worker run: chunks big enough that a worker is still computing one when the
# first arrives (200 samples, a few ms each), and enough of them that every arrival
# until the last is a chance to find one busy
KILL_SAMPLES, KILL_CHUNK = 4000, 200


def test_killed_worker_loses_no_sample(client: Any, scenario: Any) -> None:
    killed: list[int] = []
    lock = threading.Lock()

    def kill_one(done: int, total: int) -> None:
        with lock:
            if killed or done == total:
                return
            # a worker holding a chunk it has not returned yet
            busy = [w for w, keys in client.processing().items() if keys]
            if not busy:
                return
            pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    run = run_dispersion(scenario, client=client, samples=KILL_SAMPLES, seed=11,
                         chunk_size=KILL_CHUNK, progress=kill_one)
    assert killed, "no worker was busy at any arrival"
    assert run.recomputed_chunks >= 1
    assert np.array_equal(run.inputs["index"], np.arange(KILL_SAMPLES))
    tasks, _, _ = plan(scenario, method="perturbation", seed=11, samples=KILL_SAMPLES,
                       chunk_size=KILL_SAMPLES)
    _same(run.outcomes, run_chunk(tasks[0]).outcomes)


def _numba_threads() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def test_each_worker_gets_its_share_of_the_cores(client: Any) -> None:
    # two worker processes of one thread each: a compiled loop of one gets the cores over
    # the workers (unless the environment sets numba's threads), and a chunk all of them
    share = max(1, (os.cpu_count() or 1) // 2)
    if "NUMBA_NUM_THREADS" not in os.environ:
        assert set(client.run(_numba_threads).values()) == {share}
    pool = client.run(_numba_threads)
    for worker, threads in pool.items():
        assert client.submit(compiled_threads, pure=False, workers=[worker]).result() == threads
    # a worker of two threads runs two chunks at once: each gets half of its pool
    # (threads of this process: in-process transport, no sockets)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster) as threaded:
        assert threaded.submit(compiled_threads, pure=False).result() == max(
            1, _numba_threads() // 2)
    assert compiled_threads() is None  # (outside a worker: the caller's setting stays)


def test_wilson_interval_known_values() -> None:
    # 0 of 100: upper bound z^2/(n+z^2) = 0.0370; 50 of 100: 0.4038 .. 0.5962
    assert wilson_interval(0, 100) == pytest.approx((0.0, 0.036994), abs=1e-6)
    assert wilson_interval(50, 100) == pytest.approx((0.403832, 0.596168), abs=1e-6)
