"""attitude_predictor: on-line attitude prediction with van der Ha's perturbation solution.

The public API is :func:`propagate` and its :class:`PropagationResult`; the physics
lives in :mod:`attitude_predictor.core`, which imports no ROS.
"""

from attitude_predictor.core.propagation import PropagationResult, Propagator, propagate

__all__ = ["PropagationResult", "Propagator", "propagate"]
__version__ = "0.1.0"
