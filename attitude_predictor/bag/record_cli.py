"""``attitude-predictor record OUT --scenario FILE``: a simulated rosbag2 bag.

See :mod:`attitude_predictor.bag.record`. Defaults of the simulator flags are those of
``config/simulator.yaml``. Errors print one line
(``attitude-predictor record: error: ...``) and exit 2, leaving no partial bag; an
interrupted run (SIGINT, SIGTERM, SIGHUP) leaves nothing either and exits 130.
"""

from __future__ import annotations

import argparse
import math
import sys

from attitude_predictor.bag.record import STORAGES, RecordError, RecordSettings, record_bag
from attitude_predictor.bag.replay import Progress
from attitude_predictor.bag.staging import termination_as_interrupt, was_interrupted
from attitude_predictor.resources import given_or_packaged

__all__ = ["add_arguments", "run"]

_PROG = "attitude-predictor record"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = RecordSettings()
    parser.description = ("Simulate a scenario (rigid body, IMU, torque schedule) faster "
                          "than real time and write /torque_cmd, /imu, /truth and /tf to a "
                          "rosbag2 bag (bag time = header stamp = sim time).")
    parser.add_argument("out", metavar="OUT", help="bag folder to create")
    parser.add_argument("--scenario", required=True, metavar="FILE",
                        help="scenario YAML, e.g. config/scenarios/geos1_manoeuvre.yaml (a "
                             "path, or one under the package's config/)")
    parser.add_argument("--variant", default="", help="one of the scenario's variants")
    parser.add_argument("--storage", default="mcap", metavar="mcap|sqlite3",
                        help="storage plugin (default %(default)s)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="seconds of simulation (default: the scenario's duration)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing OUT (only a bag this tool wrote)")
    parser.add_argument("--imu-rate", type=float, default=defaults.imu_rate, metavar="HZ",
                        help="IMU rate, Hz of sim time (default %(default)s)")
    parser.add_argument("--truth-rate", type=float, default=defaults.truth_rate, metavar="HZ",
                        help="truth rate, Hz of sim time (default %(default)s)")
    parser.add_argument("--angular-velocity-stddev", type=float,
                        default=defaults.noise.angular_velocity_stddev, metavar="RAD_S",
                        help="gyro white noise per axis, rad/s (default %(default)s)")
    parser.add_argument("--gyro-bias", type=float, nargs=3,
                        default=list(defaults.noise.gyro_bias), metavar=("BX", "BY", "BZ"),
                        help="constant gyro bias, rad/s (default 0 0 0)")
    parser.add_argument("--orientation-stddev", type=float,
                        default=defaults.noise.orientation_stddev, metavar="RAD",
                        help="orientation noise, rad; < 0: the IMU gives no orientation "
                             "(default %(default)s)")
    parser.add_argument("--seed", type=int, default=defaults.seed,
                        help="IMU noise seed (default %(default)s)")
    parser.add_argument("--start-time", type=float, default=defaults.start_time, metavar="S",
                        help="sim time of the first sample, s (default %(default)s)")
    parser.add_argument("--body-frame-id", default=defaults.body_frame_id)
    parser.add_argument("--inertial-frame-id", default=defaults.inertial_frame_id)


def _record(args: argparse.Namespace) -> int:
    from attitude_predictor.core.scenario import ScenarioError, load_scenario
    from attitude_predictor.core.simulation import ImuNoise, SimulationError

    if args.storage not in STORAGES:
        raise RecordError(f"unknown storage {args.storage!r}; choose one of "
                          f"{', '.join(STORAGES)}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise RecordError(f"--duration must be a finite number > 0 s, got {args.duration}")
    path = given_or_packaged(args.scenario)
    try:
        scenario = load_scenario(path)
    except (ScenarioError, OSError) as exc:
        raise RecordError(f"scenario {args.scenario}: {exc}") from None
    if args.variant:
        if args.variant not in scenario.variants:
            known = ", ".join(sorted(scenario.variants)) or "none"
            raise RecordError(f"scenario {scenario.name!r} has no variant {args.variant!r} "
                              f"(known: {known})")
        scenario = scenario.variants[args.variant]
    try:
        settings = RecordSettings(
            imu_rate=args.imu_rate, truth_rate=args.truth_rate,
            noise=ImuNoise(angular_velocity_stddev=args.angular_velocity_stddev,
                           gyro_bias=tuple(args.gyro_bias),
                           orientation_stddev=args.orientation_stddev),
            seed=args.seed, start_time=args.start_time, body_frame_id=args.body_frame_id,
            inertial_frame_id=args.inertial_frame_id)
    except SimulationError as exc:
        raise RecordError(str(exc)) from None
    duration = scenario.duration if args.duration is None else args.duration
    progress = Progress(1000, label="record")
    try:
        summary = record_bag(args.out, scenario, storage=args.storage, duration=duration,
                             settings=settings, force=args.force,
                             progress=lambda f: progress.update(int(1000 * f)))
    finally:
        progress.close()
    counts = ", ".join(f"{topic} {n}" for topic, n in summary.counts.items())
    print(f"wrote {summary.path} ({summary.storage}): {counts} messages, sim time "
          f"{summary.start_time:g}..{summary.end_time:g} s")
    return 0


def run(args: argparse.Namespace) -> int:
    """Record; one line on stderr and exit code 2 for a bad setting or output path.

    SIGINT, SIGTERM and SIGHUP stop the run, leave no bag and exit 130."""
    try:
        with termination_as_interrupt():
            return _record(args)
    except (KeyboardInterrupt, Exception) as exc:
        if was_interrupted(exc):
            print(f"{_PROG}: interrupted; no bag was written", file=sys.stderr)
            return 130
        if not isinstance(exc, (RecordError, ValueError, OSError)):
            raise
        text = " ".join(str(exc).split())
        print(f"{_PROG}: error: {text}", file=sys.stderr)
        return 2
