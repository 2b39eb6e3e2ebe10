"""The truth model: a rigid body under commanded torque, and a noisy IMU looking at it.

Used by ``simulator_node`` and by ``attitude-predictor record``; imports no ROS.

* :class:`RigidBodySimulator` holds the true state (body rates, attitude, time) and
  advances it with the compiled DOP853 (:func:`~attitude_predictor.core.dop853.
  integrate_segment`, the method and step control of the numerical reference) in the
  body frame the inertia is given in. Torque is a
  zero-order hold of time-stamped commands: a command takes effect at its stamp (a
  step is split there) and holds until the next. A command stamped before the
  simulator's time cannot rewrite the past: it takes effect at once and is counted
  in :attr:`RigidBodySimulator.late_commands`.
* :class:`ImuModel` turns true states into measurements: gyro = true rate + constant
  ``gyro_bias`` + white noise (``angular_velocity_stddev``, rad/s); orientation = true
  attitude times a small random rotation (rotation vector ~ N(0, ``orientation_stddev``^2
  I), body side), or none when ``orientation_stddev < 0``. Covariances follow REP-145
  (element 0 = -1: not provided). Seeded: the same seed gives the same measurements.
* :class:`RateGrid` and :func:`simulate` produce the time-ordered stream of torque
  commands, IMU samples and truth samples that a recorder writes (all stamps = sim time).

Times are seconds of simulation time (the ROS stamps of the simulator's messages).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import dop853, reference
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.scenario import Scenario

__all__ = [
    "ImuModel",
    "ImuNoise",
    "ImuSample",
    "RateGrid",
    "RigidBodySimulator",
    "SimulationError",
    "SimulationEvent",
    "TorqueCommand",
    "TruthSample",
    "scenario_commands",
    "simulate",
    "simulator_from_scenario",
]

FloatArray = NDArray[np.float64]
Covariance = tuple[float, float, float, float, float, float, float, float, float]

_NOT_PROVIDED: Covariance = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class SimulationError(ValueError):
    """A simulator or IMU setting, or a call, that cannot describe a simulation."""


def _vector(value: ArrayLike, name: str, size: int = 3) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"{name} must be {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise SimulationError(f"{name} must be {size} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SimulationError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _time(value: float, name: str) -> float:
    try:
        t = float(value)
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"{name} must be a number of seconds, got {value!r}") from exc
    if not math.isfinite(t):
        raise SimulationError(f"{name} must be finite, got {t}")
    return t


def _diagonal(value: float) -> Covariance:
    return (value, 0.0, 0.0, 0.0, value, 0.0, 0.0, 0.0, value)


@dataclass(frozen=True)
class TorqueCommand:
    """Commanded body torque (N m) taking effect at ``time`` s and holding until the next."""

    time: float
    torque: FloatArray


@dataclass(frozen=True)
class TruthSample:
    """The true state at ``time``: body rates (rad/s) and attitude (x, y, z, w, body->inertial)."""

    time: float
    omega: FloatArray
    quaternion: FloatArray


@dataclass(frozen=True)
class ImuSample:
    """One IMU measurement as plain data, laid out like ``sensor_msgs/Imu``.

    ``orientation`` is ``None`` when the IMU gives none (``orientation_covariance[0]
    == -1``). Linear acceleration is not modelled: zeros, covariance[0] = -1.
    Covariances are row-major 3x3 (rad^2/s^2 for rates, rad^2 for orientation).
    """

    time: float
    angular_velocity: FloatArray
    angular_velocity_covariance: Covariance
    orientation: FloatArray | None
    orientation_covariance: Covariance
    linear_acceleration: FloatArray = field(default_factory=lambda: np.zeros(3))
    linear_acceleration_covariance: Covariance = _NOT_PROVIDED


SimulationEvent = TorqueCommand | ImuSample | TruthSample


class RigidBodySimulator:
    """True attitude dynamics: Euler's equations and quaternion kinematics, integrated.

    ``inertia``: 3 principal moments or a 3x3 tensor (kg m^2) in the body frame;
    ``initial_rates`` (rad/s, body), ``initial_attitude`` (x, y, z, w) at ``start_time``.
    Raises :class:`SimulationError` (or ``InertiaError``) for bad settings.
    """

    def __init__(
        self,
        inertia: ArrayLike,
        *,
        initial_rates: ArrayLike,
        initial_attitude: ArrayLike = quat.IDENTITY,
        start_time: float = 0.0,
        rtol: float = reference.DEFAULT_RTOL,
        atol: float = reference.DEFAULT_ATOL,
        max_steps: int = reference.DEFAULT_MAX_STEPS,
    ) -> None:
        self._body = RigidBody.from_inertia(inertia)
        self._omega = _vector(initial_rates, "initial_rates")
        try:
            self._quaternion = quat.as_unit(initial_attitude, name="initial_attitude")
        except quat.QuaternionError as exc:
            raise SimulationError(str(exc)) from exc
        self._time = _time(start_time, "start_time")
        if not (rtol > 0.0 and atol > 0.0):
            raise SimulationError(f"rtol and atol must be > 0, got {rtol}, {atol}")
        if max_steps < 1:
            raise SimulationError(f"max_steps must be >= 1, got {max_steps}")
        self._rtol, self._atol, self._max_steps = float(rtol), float(atol), int(max_steps)
        self._torque = np.zeros(3)
        self._pending: list[TorqueCommand] = []  # stamped after self._time, ascending
        self.late_commands = 0

    # --- state ---------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return self._time

    @property
    def omega(self) -> FloatArray:
        return self._omega.copy()

    @property
    def quaternion(self) -> FloatArray:
        return self._quaternion.copy()

    @property
    def torque(self) -> FloatArray:
        """The torque in effect now (N m, body frame)."""
        return self._torque.copy()

    @property
    def inertia(self) -> FloatArray:
        """The inertia tensor (3, 3), kg m^2, body frame."""
        return self._body.tensor.copy()

    @property
    def pending_commands(self) -> tuple[TorqueCommand, ...]:
        """Commands stamped after :attr:`time`, in the order they will take effect."""
        return tuple(self._pending)

    def state(self) -> TruthSample:
        return TruthSample(self._time, self.omega, self.quaternion)

    def set_inertia(self, inertia: ArrayLike) -> None:
        """Change the body from now on (the state is kept): fuel use, a deployment."""
        self._body = RigidBody.from_inertia(inertia)

    # --- commands ------------------------------------------------------------------------

    def command(self, time: float, torque: ArrayLike) -> bool:
        """Queue ``torque`` (N m, body) to take effect at ``time`` s.

        Returns False for a late command (stamped before :attr:`time`), which takes
        effect at once. A command with the stamp of a queued one replaces it.
        """
        t = _time(time, "command time")
        vec = _vector(torque, "torque")
        if t <= self._time:
            self._torque = vec
            if t < self._time:
                self.late_commands += 1
                return False
            return True
        stamps = [c.time for c in self._pending]
        i = int(np.searchsorted(stamps, t, side="left"))
        if i < len(stamps) and stamps[i] == t:
            self._pending[i] = TorqueCommand(t, vec)
        else:
            self._pending.insert(i, TorqueCommand(t, vec))
        return True

    def _apply_due(self) -> None:
        while self._pending and self._pending[0].time <= self._time:
            self._torque = self._pending.pop(0).torque

    # --- stepping ------------------------------------------------------------------------

    def advance(self, times: ArrayLike) -> list[TruthSample]:
        """Advance to ``times[-1]`` and return the true state at each of ``times``.

        ``times`` are sorted and not before :attr:`time`. The step is split at every
        queued command's stamp; between stamps one integration reports all times from
        its dense output. Raises ``StepBudgetExceeded`` if the integrator runs away.
        """
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if t.ndim != 1 or t.size == 0:
            return []
        if not np.all(np.isfinite(t)):
            raise SimulationError("times must be finite")
        if np.any(np.diff(t) < 0.0):
            raise SimulationError("times must be sorted")
        if t[0] < self._time:
            raise SimulationError(f"cannot step back in time: asked for {t[0]!r} s, "
                                  f"the simulation is at {self._time!r} s")
        n = len(t)
        omega, quaternion = np.empty((n, 3)), np.empty((n, 4))
        end = float(t[-1])
        done = 0
        self._apply_due()
        while True:
            stop = end
            if self._pending and self._pending[0].time < end:
                stop = self._pending[0].time
            upper = int(np.searchsorted(t, stop, side="right"))
            duration = stop - self._time
            local = np.clip(t[done:upper] - self._time, 0.0, duration)
            seg = dop853.integrate_segment(
                self._body.tensor, self._omega, self._quaternion, self._torque, duration,
                local, rtol=self._rtol, atol=self._atol, max_steps=self._max_steps)
            omega[done:upper], quaternion[done:upper] = seg.omega, seg.quaternion
            done = upper
            self._omega, self._quaternion, self._time = seg.end_omega, seg.end_quaternion, stop
            self._apply_due()
            if stop >= end:
                break
        return [TruthSample(float(t[i]), omega[i], quaternion[i]) for i in range(n)]

    def advance_to(self, time: float) -> TruthSample:
        """Advance to ``time`` s and return the state there."""
        return self.advance([_time(time, "time")])[-1]


@dataclass(frozen=True)
class ImuNoise:
    """IMU error model. ``orientation_stddev < 0``: the IMU provides no orientation."""

    angular_velocity_stddev: float = 0.0  # rad/s, per axis, white
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, constant
    orientation_stddev: float = -1.0  # rad, per axis of a small rotation

    def __post_init__(self) -> None:
        s = self.angular_velocity_stddev
        if not (math.isfinite(s) and s >= 0.0):
            raise SimulationError(f"angular_velocity_stddev must be a finite number >= 0 rad/s, "
                                  f"got {s}")
        bias = _vector(self.gyro_bias, "gyro_bias")
        object.__setattr__(self, "gyro_bias", (float(bias[0]), float(bias[1]), float(bias[2])))
        if not math.isfinite(self.orientation_stddev):
            raise SimulationError(f"orientation_stddev must be finite (< 0: no orientation), "
                                  f"got {self.orientation_stddev}")

    @property
    def provides_orientation(self) -> bool:
        return self.orientation_stddev >= 0.0


class ImuModel:
    """A seeded IMU: :meth:`measure` turns true states into :class:`ImuSample`.

    Gyro noise and orientation noise come from two independent streams of one seed,
    and both are drawn for every sample whatever the settings, so the n-th sample's
    noise depends only on the seed and n (changing a stddev scales it; measuring in
    batches or one at a time gives the same numbers).
    """

    def __init__(self, noise: ImuNoise | None = None, *, seed: int = 0) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise SimulationError(f"seed must be an integer >= 0, got {seed!r}")
        self.noise = noise if noise is not None else ImuNoise()
        gyro_seed, orientation_seed = np.random.SeedSequence(int(seed)).spawn(2)
        self._gyro_rng = np.random.default_rng(gyro_seed)
        self._orientation_rng = np.random.default_rng(orientation_seed)

    @property
    def noise(self) -> ImuNoise:
        return self._noise

    @noise.setter
    def noise(self, value: ImuNoise) -> None:
        if not isinstance(value, ImuNoise):
            raise SimulationError(f"noise must be an ImuNoise, got {type(value).__name__}")
        self._noise = value

    def measure(self, truth: Sequence[TruthSample]) -> list[ImuSample]:
        """One measurement per true state, in order."""
        n = len(truth)
        if n == 0:
            return []
        gyro_noise = self._gyro_rng.standard_normal((n, 3))
        rotation_noise = self._orientation_rng.standard_normal((n, 3))
        noise = self._noise
        bias = np.asarray(noise.gyro_bias)
        rate_cov = _diagonal(noise.angular_velocity_stddev ** 2)
        rates = np.array([s.omega for s in truth]) + bias + (
            noise.angular_velocity_stddev * gyro_noise)
        orientations: list[FloatArray | None] = [None] * n
        orientation_cov = _NOT_PROVIDED
        if noise.provides_orientation:
            orientation_cov = _diagonal(noise.orientation_stddev ** 2)
            small = quat.from_rotation_vector(noise.orientation_stddev * rotation_noise)
            measured = quat.normalize(quat.multiply(np.array([s.quaternion for s in truth]),
                                                    small))
            orientations = list(measured)
        return [ImuSample(time=sample.time, angular_velocity=rates[i],
                          angular_velocity_covariance=rate_cov, orientation=orientations[i],
                          orientation_covariance=orientation_cov)
                for i, sample in enumerate(truth)]

    def measure_one(self, truth: TruthSample) -> ImuSample:
        return self.measure([truth])[0]


class RateGrid:
    """Sample times ``start + k / rate`` (k = 0, 1, ...), handed out once each.

    Computed from ``k`` (no accumulated rounding). ``rate == 0`` hands out nothing.
    """

    def __init__(self, start: float, rate: float) -> None:
        self.start = _time(start, "grid start")
        if not (math.isfinite(rate) and rate >= 0.0):
            raise SimulationError(f"rate must be a finite number >= 0 Hz, got {rate}")
        self.rate = float(rate)
        self._next = 0

    @property
    def next_time(self) -> float:
        """The next time to hand out (inf for a zero rate)."""
        return self.start + self._next / self.rate if self.rate > 0.0 else math.inf

    def take_until(self, time: float) -> FloatArray:
        """All not yet handed out times <= ``time``, ascending."""
        if self.rate <= 0.0 or time < self.start:
            return np.empty(0)
        last = math.floor((time - self.start) * self.rate + 1e-9)
        while last >= self._next and self.start + last / self.rate > time:
            last -= 1  # the +1e-9 guard against rounding must not overshoot
        if last < self._next:
            return np.empty(0)
        k = np.arange(self._next, last + 1, dtype=np.float64)
        self._next = last + 1
        return np.asarray(self.start + k / self.rate, dtype=np.float64)


def scenario_commands(scenario: Scenario, *, start_time: float) -> tuple[TorqueCommand, ...]:
    """The scenario's torque schedule as commands stamped ``start_time + t``."""
    origin = _time(start_time, "start_time")
    return tuple(TorqueCommand(origin + t, np.asarray(torque, dtype=np.float64))
                 for t, torque in scenario.torque_schedule)


def simulator_from_scenario(scenario: Scenario, *, start_time: float) -> RigidBodySimulator:
    """A simulator in the scenario's initial state at ``start_time`` (no commands queued)."""
    return RigidBodySimulator(scenario.inertia, initial_rates=scenario.initial_rates,
                              initial_attitude=scenario.initial_attitude, start_time=start_time)


def simulate(
    simulator: RigidBodySimulator,
    imu: ImuModel,
    *,
    duration: float,
    imu_rate: float,
    truth_rate: float,
    commands: Sequence[TorqueCommand] = (),
    chunk: float = 1.0,
) -> Iterator[SimulationEvent]:
    """Run ``duration`` s from the simulator's time; yield events in time order.

    Yields each command at its stamp, IMU samples at ``imu_rate`` Hz and truth samples
    at ``truth_rate`` Hz on grids starting at the simulator's time (both ends
    included); at one time a command comes before the IMU sample, the IMU sample
    before the truth sample. The simulator is advanced ``chunk`` s at a time, so
    memory does not grow with the duration.
    """
    span = _time(duration, "duration")
    if span < 0.0:
        raise SimulationError(f"duration must be >= 0 s, got {span}")
    if not (math.isfinite(chunk) and chunk > 0.0):
        raise SimulationError(f"chunk must be > 0 s, got {chunk}")
    start = simulator.time
    end = start + span
    queue = sorted(commands, key=lambda c: c.time)
    for command in queue:
        simulator.command(command.time, command.torque)
    imu_grid, truth_grid = RateGrid(start, imu_rate), RateGrid(start, truth_rate)
    upto, emitted = start, 0
    while True:
        upto = min(upto + chunk, end) if upto < end else end
        imu_times, truth_times = imu_grid.take_until(upto), truth_grid.take_until(upto)
        times = np.union1d(imu_times, truth_times)
        states = {s.time: s for s in simulator.advance(times)} if times.size else {}
        events: list[tuple[float, int, SimulationEvent]] = []
        while emitted < len(queue) and queue[emitted].time <= upto:
            events.append((queue[emitted].time, 0, queue[emitted]))
            emitted += 1
        for sample in imu.measure([states[float(t)] for t in imu_times]):
            events.append((sample.time, 1, sample))
        events.extend((float(t), 2, states[float(t)]) for t in truth_times)
        events.sort(key=lambda e: (e[0], e[1]))
        yield from (e[2] for e in events)
        if upto >= end:
            break
