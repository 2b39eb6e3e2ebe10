"""What a propagation returns: the states at the requested times
(:class:`PropagationResult`) and how each segment was computed (:class:`SegmentReport`;
a one-call forecast's perturbation segments as a :class:`SegmentLog`, made from the
compiled chain's log when first read)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.settings import Method

__all__ = ["PropagationResult", "SegmentLog", "SegmentReport", "perturbation_segments",
           "segment_report"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SegmentReport:
    """One rectification segment: [start, end] s after the epoch, how it was computed.

    ``eps``: largest zeroth-order transverse rate over spin rate on the segment;
    ``axial_spin_change``: |Tz| (end - start) / (Iz * spin rate), the relative spin
    change the axial torque makes. Both must be <= eps_max for the perturbation
    solution to be used (inf where it could not be evaluated).
    """

    start: float
    end: float
    method: Method
    eps: float
    axial_spin_change: float = 0.0


@dataclass(frozen=True)
class PropagationResult:
    """States at the requested times, in the user's body frame.

    ``omega`` and ``angular_acceleration`` are body-frame rad/s and rad/s^2;
    ``quaternion`` is (x, y, z, w), Hamilton, rotating body-frame vectors into the
    inertial frame. ``spin_axis`` is the principal spin axis (body frame, pointing so
    that the initial spin rate is positive); ``spin_rate`` is ``omega . spin_axis`` and
    ``spin_angle`` its integral since the epoch. ``eps`` is the largest zeroth-order
    transverse rate over spin rate of any segment; ``valid`` is false when any segment
    fell outside validity (``eps > eps_max``, a relative spin change from the axial torque
    over the segment above ``eps_max``, spin not positive, ``K`` too small) and was
    integrated numerically. ``method_used`` is ``"perturbation"``, ``"numerical"``
    or ``"mixed"``.

    ``rate_error_estimate`` (rad/s) and ``attitude_error_estimate`` (rad), per point:
    the size of the neglected orders, i.e. the distance to the solution of higher order
    (rates two orders up, attitude one) chained over the same segments from its own
    states (:mod:`attitude_predictor.core.series.chain`, which says at which points the
    companion is evaluated and how the rows between are interpolated), so that the rates'
    error feeding the attitude and the growth over chained segments are in it; held
    constant over numerical segments. ``None`` when the propagator was built with
    ``error_estimate=False``.
    """

    times: FloatArray
    omega: FloatArray
    quaternion: FloatArray
    eps: float
    valid: bool
    method_used: str
    spin_axis: FloatArray
    spin_rate: FloatArray
    spin_angle: FloatArray
    angular_acceleration: FloatArray
    segments: Sequence[SegmentReport]  # a tuple, or a SegmentLog (equal to one)
    rate_error_estimate: FloatArray | None = None
    attitude_error_estimate: FloatArray | None = None
    # forecast uncertainty (attitude_predictor.core.covariance): (N, 3, 3) covariances of
    # the true state about this prediction (rates rad^2/s^2; attitude rad^2 of dtheta,
    # q_true = quaternion (x) Exp(dtheta), body frame) and where they are trustworthy (N,);
    # None without uncertainty input
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None
    covariance_valid: NDArray[np.bool_] | None = None


class SegmentLog(Sequence[SegmentReport]):
    """The :class:`SegmentReport` s of a one-call propagation's perturbation segments,
    made from its segment log (rows start, end, eps, axial spin change) when first read:
    a long chained forecast logs hundreds of segments and most callers read only their
    number. A sequence equal to the tuple of its reports (and hashed as it)."""

    __slots__ = ("_log", "_reports")

    def __init__(self, log: FloatArray) -> None:
        self._log = log
        self._reports: tuple[SegmentReport, ...] | None = None

    def _made(self) -> tuple[SegmentReport, ...]:
        reports = self._reports
        if reports is None:
            reports = self._reports = tuple(segment_report(*row) for row in self._log.tolist())
        return reports

    def __len__(self) -> int:
        return len(self._log)

    @overload
    def __getitem__(self, index: int) -> SegmentReport: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[SegmentReport, ...]: ...

    def __getitem__(self, index: int | slice) -> SegmentReport | tuple[SegmentReport, ...]:
        return self._made()[index]

    def __iter__(self) -> Iterator[SegmentReport]:
        return iter(self._made())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (SegmentLog, tuple)):
            return self._made() == tuple(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self._made())

    def __add__(self, other: Sequence[SegmentReport]) -> tuple[SegmentReport, ...]:
        return self._made() + tuple(other)

    def __repr__(self) -> str:
        return repr(self._made())


def segment_report(start: float, end: float, eps: float, axial: float) -> SegmentReport:
    """A perturbation segment's report; the dataclass's fields set in the new object's own
    ``__dict__`` (its frozen constructor was a large part of a long chained forecast)."""
    report: SegmentReport = object.__new__(SegmentReport)
    fields = report.__dict__
    fields["start"] = start
    fields["end"] = end
    fields["method"] = "perturbation"
    fields["eps"] = eps
    fields["axial_spin_change"] = axial
    return report


def perturbation_segments(log: FloatArray) -> tuple[SegmentLog, float]:
    """The segments of log rows ``(S, 4)`` (start, end, eps, axial; copied: the log keeps
    only its rows, not the call's whole buffer) and the largest eps (NaN skipped, as
    ``max``)."""
    largest = -math.inf
    for eps in log[:, 2].tolist():
        if eps > largest:
            largest = eps
    return SegmentLog(log.copy()), largest
