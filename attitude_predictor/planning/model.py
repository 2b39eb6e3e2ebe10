"""The two models a plan runs on: the perturbation solution and the numerical reference.

A planner asks a model for the states of one body at a few times, for one initial
state and torque schedule per case (:meth:`Model.states`). The perturbation model is
one :class:`~attitude_predictor.core.propagation.Propagator` (the inertia is fixed, so
the series are compiled once); the numerical model integrates Euler's equations with
DOP853 at a given tolerance (the verification, and the peer the benchmark times). A
batched propagation of many cases replaces the loop in :meth:`PerturbationModel.states`
and nothing else.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import reference
from attitude_predictor.core.propagation import Propagator, normalize_schedule
from attitude_predictor.core.rigid_body import RigidBody

__all__ = [
    "SETTINGS",
    "Case",
    "Model",
    "NumericalModel",
    "PerturbationModel",
    "States",
    "check_settings",
]

FloatArray = NDArray[np.float64]
Schedule = Sequence[tuple[float, ArrayLike]]
Case = tuple[ArrayLike, Schedule]  # (omega0 rad/s body frame, torque schedule)

# The Propagator settings a plan passes through (``**settings`` of the planners).
SETTINGS = ("rate_order", "attitude_order", "rectify_interval", "spin_axis", "eps_max")


def check_settings(settings: dict[str, Any], *, caller: str) -> dict[str, Any]:
    """``settings`` if every key is a propagation setting, else a ValueError naming it."""
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise ValueError(f"{caller}: unknown propagation setting(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(SETTINGS)}")
    return dict(settings)


@dataclass(frozen=True)
class States:
    """States of one case at the requested times, body frame.

    ``omega`` (N, 3) rad/s, ``quaternion`` (N, 4) x y z w body to inertial,
    ``spin_angle`` (N,) rad since the epoch about ``spin_axis`` (body unit vector),
    ``attitude_error`` and ``rate_error`` (N,) the model's own error estimate (rad,
    rad/s; zero for the numerical model).
    """

    omega: FloatArray
    quaternion: FloatArray
    spin_angle: FloatArray
    spin_axis: FloatArray
    attitude_error: FloatArray
    rate_error: FloatArray


class Model(Protocol):
    """What a planner needs of a propagator."""

    body: RigidBody

    def states(self, cases: Sequence[Case], q0: ArrayLike, times: ArrayLike) -> list[States]:
        """One :class:`States` per case, at ``times`` s after the epoch."""
        ...


class PerturbationModel:
    """The perturbation solution for one body (``settings``: as :class:`Propagator`)."""

    def __init__(self, inertia: ArrayLike, *, error_estimate: bool = False,
                 **settings: Any) -> None:
        self.settings = dict(settings)
        self.propagator = Propagator(inertia, error_estimate=error_estimate, **settings)
        self.body = self.propagator.body

    def with_error_estimate(self) -> PerturbationModel:
        """The same model, also returning its truncation-error estimate."""
        return PerturbationModel(self.body.tensor, error_estimate=True, **self.settings)

    def states(self, cases: Sequence[Case], q0: ArrayLike, times: ArrayLike) -> list[States]:
        out = []
        for omega0, schedule in cases:
            r = self.propagator.propagate(omega0, q0, list(schedule), times)
            zeros = np.zeros(len(r.times))
            out.append(States(
                omega=r.omega, quaternion=r.quaternion, spin_angle=r.spin_angle,
                spin_axis=r.spin_axis,
                attitude_error=(zeros if r.attitude_error_estimate is None
                                else r.attitude_error_estimate),
                rate_error=zeros if r.rate_error_estimate is None else r.rate_error_estimate))
        return out


class NumericalModel:
    """Euler's equations and the quaternion kinematics, DOP853 at ``rtol`` (atol = rtol *
    ``atol_ratio``), in the user's body frame. The spin axis is the perturbation
    solution's (the principal axis of the largest initial rate component, or
    ``spin_axis``)."""

    def __init__(self, inertia: ArrayLike, *, rtol: float = reference.DEFAULT_RTOL,
                 atol_ratio: float = reference.DEFAULT_ATOL / reference.DEFAULT_RTOL,
                 spin_axis: str | None = None, max_steps: int = reference.DEFAULT_MAX_STEPS,
                 **_ignored: Any) -> None:
        self.body = RigidBody.from_inertia(inertia)
        self.rtol = float(rtol)
        self.atol = float(rtol * atol_ratio)
        self.max_steps = max_steps
        self.spin_axis = None if spin_axis == "auto" else spin_axis
        self.steps = 0  # integrator steps taken so far (all calls)

    def states(self, cases: Sequence[Case], q0: ArrayLike, times: ArrayLike) -> list[States]:
        t = np.asarray(times, dtype=np.float64)
        q = np.asarray(q0, dtype=np.float64)
        q = q / np.linalg.norm(q)
        out = []
        for omega0, schedule in cases:
            w0 = np.asarray(omega0, dtype=np.float64)
            axis = self.body.frame_for(w0, self.spin_axis).spin_axis_body
            sol = reference.integrate(self.body.tensor, w0, q, normalize_schedule(list(schedule)),
                                      t, rtol=self.rtol, atol=self.atol,
                                      max_steps=self.max_steps)
            self.steps += sol.steps
            zeros = np.zeros(len(t))
            out.append(States(omega=sol.omega, quaternion=sol.quaternion,
                              spin_angle=sol.rate_integral @ axis, spin_axis=axis,
                              attitude_error=zeros, rate_error=zeros))
        return out
