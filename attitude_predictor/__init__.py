"""attitude_predictor: on-line attitude prediction with van der Ha's perturbation solution.

The public API is :func:`propagate` and its :class:`PropagationResult`, and
:func:`propagate_batch` (many samples at once; :func:`propagate_batch_schedules` with a
torque schedule per sample) and its :class:`BatchResult`; the physics
lives in :mod:`attitude_predictor.core`, which imports no ROS.
"""

from attitude_predictor.core.batch import BatchResult, propagate_batch, propagate_batch_schedules
from attitude_predictor.core.propagation import PropagationResult, Propagator, propagate

__all__ = ["BatchResult", "PropagationResult", "Propagator", "propagate", "propagate_batch",
           "propagate_batch_schedules"]
__version__ = "0.1.0"


def __getattr__(name: str) -> object:
    """``attitude_predictor.plan``: the planning API, imported on first use."""
    if name == "plan":
        import importlib

        return importlib.import_module("attitude_predictor.planning")
    raise AttributeError(f"module 'attitude_predictor' has no attribute {name!r}")
