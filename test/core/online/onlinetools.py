"""Test helpers: the predictor's records from float-second stamps (tests read better in s).

``stamp``/``now`` in float seconds are rounded to integer ns once, as a message's stamp
is; a stamp that is not a finite number becomes ``stamp_ns=None`` (no valid stamp).
"""

from __future__ import annotations

import math
from typing import Any

from attitude_predictor.core.online import (
    ImuMeasurement,
    OnlinePredictor,
    Outcome,
    TorqueCommand,
)

__all__ = ["add_imu", "add_torque", "ns"]


def ns(t: float) -> int:
    return round(t * 1e9)


def _stamp(t: Any) -> int | None:
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        return None
    if isinstance(t, int):
        return t * 1_000_000_000  # exact, however large: the predictor judges it
    return ns(t) if math.isfinite(t) else None


def add_imu(p: OnlinePredictor, *, stamp: Any, rates: Any, now: float,
            orientation: Any = None, orientation_known: Any = True, frame_id: Any = "",
            angular_velocity_covariance: Any = None,
            orientation_covariance: Any = None) -> Outcome:
    m = ImuMeasurement(stamp_ns=_stamp(stamp), rates=rates, orientation=orientation,
                       orientation_known=orientation_known, frame_id=frame_id,
                       angular_velocity_covariance=(() if angular_velocity_covariance is None
                                                    else angular_velocity_covariance),
                       orientation_covariance=(() if orientation_covariance is None
                                               else orientation_covariance))
    return p.add_imu(m, now_ns=ns(now))


def add_torque(p: OnlinePredictor, *, stamp: Any, torque: Any, now: float,
               frame_id: Any = "", late_joiner: bool = False) -> Outcome:
    return p.add_torque_command(TorqueCommand(stamp_ns=_stamp(stamp), torque=torque,
                                              frame_id=frame_id, late_joiner=late_joiner),
                                now_ns=ns(now))
