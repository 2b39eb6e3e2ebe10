"""Build the compile caches a node start needs: ``python -m attitude_predictor.compile_cache``.

Run at set-up (``make venv``; ``colcon build`` runs it against the installed copy through
``setup.py``'s install step), so the first node start loads machine code instead of
compiling it. The build itself, every kernel from nothing: 280-330 s measured on an idle
2-core machine (the covariance's linear response about 80 s of it, the chained solution
and its callers most of the rest).

Two caches:

* numba's, for every ``cache=True`` kernel: files ``*.nbi`` / ``*.nbc`` in the
  ``__pycache__`` folder next to each kernel's source file (``NUMBA_CACHE_DIR``, when
  set, instead). numba keys them on the source file's path (and stamps them with its
  contents), so the editable checkout (``make venv``) and a colcon install (its own
  copy of the sources, ``install/attitude_predictor/lib/python3.*/site-packages``) each
  have their own, built by their own set-up step. Each entry is also stamped with a
  digest of all of ``attitude_predictor/core``
  (:mod:`attitude_predictor.core.machine_code`: a kernel holds what it inlines from
  other files). Stale (a core source edited since, or a different numba): numba
  compiles the kernel again on first use and rewrites the entry, once. Unwritable
  folder: numba falls back to its user-wide cache (``$NUMBA_CACHE_DIR`` /
  ``~/.cache/numba`` style locators) and compiles once per process where none is
  writable.
* the series structures (:func:`attitude_predictor.core.series.structure.cache_directory`:
  ``$ATTITUDE_PREDICTOR_CACHE`` or ``~/.cache/attitude_predictor``, keyed by the
  derivation's source, shared by every copy of the same version). Unwritable: traced
  again per process (about a second), no failure.

What it runs: the predictor of ``config/predictor.yaml``'s defaults (error estimate
on, 101-point forecasts) and the same with ``rectification: filter``, each through its
warm-up, a few measurements, a forecast (the node's forecast thread's way and the
predictor's own) and a state, the path of a node's first forecast.
"""

from __future__ import annotations

import sys
import time

__all__ = ["build", "compiled_kernels", "main"]


def compiled_kernels() -> tuple[int, str | None]:
    """(kernels this process compiled instead of loading from the cache, the cache
    folder of the first such kernel): 0 with a warm cache."""
    from numba.core.registry import CPUDispatcher

    count, folder = 0, None
    for name, module in list(sys.modules.items()):
        if not name.startswith("attitude_predictor") or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, CPUDispatcher):
                misses = sum(value.stats.cache_misses.values())
                if misses:
                    count += misses
                    folder = folder or value.stats.cache_path
    return count, folder


def build() -> float:
    """Compile (or load) everything a node's first forecast, a fallback, the batch path and
    the simulator use; seconds it took."""
    started = time.perf_counter()
    from attitude_predictor.core.online import ImuMeasurement, OnlinePredictor, PredictorConfig

    stamp = 1_765_000_000_000_000_000
    for rectification in ("reset", "filter"):  # the default, and the filter's kernels
        predictor = OnlinePredictor(PredictorConfig.from_mapping(
            {"rectification": rectification}))
        predictor.warm_up()
        for k in range(3):
            t = stamp + k * 1_000_000
            predictor.add_imu(ImuMeasurement(stamp_ns=t, rates=(0.01, 0.02, 1.15),
                                             orientation_known=False), now_ns=t)
        predictor.forecaster().compute(predictor.forecast_request())  # type: ignore[arg-type]
        predictor.forecast()
        predictor.state_at_ns(stamp + 3_000_000)
    # a tumble (eps > eps_max): the compiled DOP853 of the fallback; and the batch path
    import attitude_predictor as ap

    ap.propagate((100.0, 120.0, 150.0), (4.0, 3.0, 10.0), (0.0, 0.0, 0.0, 1.0),
                 (0.0, 0.0, 0.0), [0.0, 0.05, 0.1])
    ap.propagate_batch((100.0, 120.0, 150.0), [(0.02, -0.01, 1.0), (0.01, 0.02, 1.1)],
                       (0.0, 0.0, 0.0, 1.0), (0.1, -0.05, 0.02), [0.0, 1.0, 2.0])
    # a batch of many bodies: their series filled on threads
    import numpy as np

    from attitude_predictor.core.series import structure

    bodies = 2 * structure._PARALLEL_BODIES
    ap.propagate_batch(np.array([100.0, 120.0, 150.0]) * np.linspace(1.0, 1.01, bodies)[:, None],
                       np.tile([0.02, -0.01, 1.0], (bodies, 1)), (0.0, 0.0, 0.0, 1.0),
                       (0.1, -0.05, 0.02), [0.0, 1.0])
    # a repeat forecast of plain arrays: its inputs checked in the one compiled call

    for estimate in (True, False):
        propagator = ap.Propagator((100.0, 120.0, 150.0), error_estimate=estimate)
        for _ in range(2):
            propagator.propagate(np.array([0.02, -0.01, 1.0]), np.array([0.0, 0.0, 0.0, 1.0]),
                                 np.array([0.1, -0.05, 0.02]), np.linspace(0.0, 2.0, 3))
    # a forecast covariance at few and at dense outputs (the inertia sigma points' node
    # grid); the linearised part's kernel with it
    for count in (3, 400):
        ap.propagate((100.0, 120.0, 150.0), (0.02, -0.01, 1.0), (0.0, 0.0, 0.0, 1.0),
                     (0.1, -0.05, 0.02), [0.02 * k for k in range(count)],
                     omega0_covariance=[[1e-8, 0, 0], [0, 1e-8, 0], [0, 0, 1e-8]],
                     q0_covariance=[[1e-6, 0, 0], [0, 1e-6, 0], [0, 0, 1e-6]],
                     inertia_stddev=0.02, torque_stddev=(0.03, 0.0175))
    # the dispersion's outcomes (its workers load them at start-up)
    from attitude_predictor.dispersion.outcomes import compute_outcomes

    grid = np.linspace(0.0, 2.0, 5)
    compute_outcomes(times=grid, window_index=0, omega=np.tile([0.02, -0.01, 1.0], (1, 5, 1)),
                     quaternion=np.tile([0.0, 0.0, 0.0, 1.0], (1, 5, 1)),
                     inertia=np.array([[100.0, 120.0, 150.0]]),
                     moments=np.array([[100.0, 120.0, 150.0]]),
                     spin_axis_body=np.array([[0.0, 0.0, 1.0]]), spin_index=2,
                     nominal_axis_inertial=None, limit=None)
    # the simulator (simulator_node, record): its own DOP853 calls
    from attitude_predictor.core.simulation import RigidBodySimulator

    RigidBodySimulator(inertia=(100.0, 150.0, 185.42),
                       initial_rates=(0.01, -0.02, 1.15)).advance([0.1, 0.2])
    return time.perf_counter() - started


def main() -> int:
    seconds = build()
    import attitude_predictor

    print(f"attitude_predictor compile cache ready for {attitude_predictor.__file__} "
          f"({seconds:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
