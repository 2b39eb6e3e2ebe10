"""The on-line predictor, one module per job (see :mod:`.predictor` for the overview).

The names most callers need are re-exported here: the facade :class:`OnlinePredictor`,
its records and results, the configuration and the reason strings.
"""

from attitude_predictor.core.online.config import (
    MAX_FORECAST_POINTS,
    PARAMETERS,
    ConfigError,
    ParameterSpec,
    PredictorConfig,
    forecast_times,
)
from attitude_predictor.core.online.forecast import Forecast, State
from attitude_predictor.core.online.intake import (
    ABSURD_MAGNITUDE,
    DUPLICATE_STAMP,
    FUTURE_STAMP,
    IMU,
    INPUTS,
    NON_FINITE,
    OUT_OF_ORDER,
    PROPAGATION_FAILED,
    QUEUE_FULL,
    REASONS,
    STALE_COMMAND,
    TORQUE,
    UNCONFIRMED_JUMP,
    WRONG_FRAME,
    ZERO_QUATERNION,
    ZERO_QUATERNION_NORM,
    ImuMeasurement,
    TorqueCommand,
    seconds_to_ns,
    stamp_ns,
)
from attitude_predictor.core.online.monitor import (
    RESET_GAP,
    RESET_REASONS,
    RESET_TIME_JUMP,
    Counters,
    InputCounters,
)
from attitude_predictor.core.online.predictor import (
    Forecaster,
    ForecastRequest,
    MeasurementStatus,
    OnlinePredictor,
    Outcome,
)

__all__ = [
    "ABSURD_MAGNITUDE", "DUPLICATE_STAMP", "FUTURE_STAMP", "IMU", "INPUTS",
    "MAX_FORECAST_POINTS", "NON_FINITE", "OUT_OF_ORDER", "PARAMETERS", "PROPAGATION_FAILED",
    "QUEUE_FULL", "REASONS", "RESET_GAP", "RESET_REASONS", "RESET_TIME_JUMP",
    "STALE_COMMAND", "TORQUE", "UNCONFIRMED_JUMP", "WRONG_FRAME", "ZERO_QUATERNION",
    "ZERO_QUATERNION_NORM", "ConfigError", "Counters", "Forecast", "ForecastRequest",
    "Forecaster", "ImuMeasurement",
    "InputCounters", "MeasurementStatus", "OnlinePredictor", "Outcome", "ParameterSpec",
    "PredictorConfig", "State", "TorqueCommand", "forecast_times", "seconds_to_ns", "stamp_ns",
]
