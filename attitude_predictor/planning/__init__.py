"""Manoeuvre planning on the perturbation solution, verified by the numerical reference.

* :func:`burn_duration`: how long to fire a constant torque to keep a target spin rate;
* :func:`torque_direction`: the torque direction in a body plane that minimises an
  objective (eq. (46)'s scan shift, spin-axis drift, transverse rate) over a set of
  possible initial states;
* :func:`optimise`: the free parameters of a torque schedule (:class:`ScheduleTemplate`
  of :class:`Pulse` s) that minimise an objective, with scipy.optimize.

Every plan is computed on the perturbation solution and checked at its answer by the
numerical integration (DOP853); the results say whether that check passed (``verified``).
Available as ``attitude_predictor.plan``.
"""

from attitude_predictor.planning.burn import BurnDurationResult, burn_duration
from attitude_predictor.planning.direction import TorqueDirectionResult, torque_direction
from attitude_predictor.planning.objectives import OBJECTIVES, nutation_angle, scan_shift
from attitude_predictor.planning.schedule import (
    OptimisationResult,
    Pulse,
    ScheduleTemplate,
    optimise,
)

__all__ = [
    "OBJECTIVES",
    "BurnDurationResult",
    "OptimisationResult",
    "Pulse",
    "ScheduleTemplate",
    "TorqueDirectionResult",
    "burn_duration",
    "nutation_angle",
    "optimise",
    "scan_shift",
    "torque_direction",
]
