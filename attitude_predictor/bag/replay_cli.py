"""``attitude-predictor replay BAG``: replay a bag through the predictor and score it.

See :mod:`attitude_predictor.bag.replay` for what is fed, how the topics and parameters
are chosen and how forecasts are scored; :mod:`attitude_predictor.bag.report` for the
report. Every output (``--report``, ``--write-bag``) is checked before the work and
staged (:mod:`attitude_predictor.bag.staging`), and all are committed together at the
end. Errors print one line (``attitude-predictor replay: error: ...``) and exit 2;
nothing (no report, no ``--write-bag`` output) is left from a run that failed or was
interrupted (SIGINT, SIGTERM, SIGHUP: exit 130).
"""

from __future__ import annotations

import argparse
import sys

from attitude_predictor.bag.replay import (
    DEFAULT_HORIZONS,
    NONE,
    OutputBag,
    Progress,
    ReplayError,
    ReplayResult,
    build_config,
    imu_rejection_error,
    load_params,
    open_bag,
    parse_horizons,
    replay_offline,
    select_topics,
)
from attitude_predictor.bag.report import (
    ReportError,
    ReportSeries,
    build_report,
    format_summary,
    plot_names,
    write_report_files,
)
from attitude_predictor.bag.staging import (
    StagedOutputs,
    StagingError,
    termination_as_interrupt,
    was_interrupted,
)

__all__ = ["add_arguments", "run"]

_PROG = "attitude-predictor replay"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Replay a rosbag2 bag (mcap or sqlite3) through the predictor the "
                          "node runs and score its forecasts against the truth topic (or, "
                          "without one, the rates against later IMU measurements).")
    parser.add_argument("bag", metavar="BAG", help="bag folder, or a .mcap / .db3 file")
    parser.add_argument("--imu-topic", metavar="T",
                        help="sensor_msgs/msg/Imu topic (default /imu, else the only one)")
    parser.add_argument("--torque-topic", metavar="T",
                        help="geometry_msgs/msg/WrenchStamped topic (default /torque_cmd, "
                             f"else the only one; {NONE}: zero torque)")
    parser.add_argument("--truth-topic", metavar="T",
                        help="nav_msgs/msg/Odometry truth topic (default /truth; no other "
                             f"Odometry topic is taken unless named here; {NONE}: score the "
                             "rates against later IMU measurements)")
    parser.add_argument("--params", metavar="FILE",
                        help="predictor parameters (ROS params file as config/predictor.yaml)")
    parser.add_argument("--inertia", type=float, nargs="+", metavar="I",
                        help="inertia, kg m^2: 3 principal moments or 9 tensor numbers")
    parser.add_argument("--horizons", default=",".join(f"{h:g}" for h in DEFAULT_HORIZONS),
                        metavar="H1,H2,...", help="forecast horizons to score, s "
                                                  "(default %(default)s)")
    parser.add_argument("--report", metavar="DIR",
                        help="write report.json, report.md and PNG plots into DIR (a new "
                             "or empty folder, or a report folder of this tool, replaced)")
    parser.add_argument("--through-node", action="store_true",
                        help="publish the bag into a real predictor_node (in-process, sim "
                             "time) and score what it publishes")
    parser.add_argument("--write-bag", metavar="OUT",
                        help="write the input bag plus the predictor's outputs as a new "
                             "mcap bag")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --write-bag output (only a bag this tool "
                             "wrote)")
    parser.add_argument("--node-timeout", type=float, default=10.0, metavar="S",
                        help="--through-node: seconds to wait for the node on each message "
                             "(default %(default)s)")


def _replay(args: argparse.Namespace) -> int:
    horizons = parse_horizons(args.horizons)
    params = load_params(args.params) if args.params else None
    if args.inertia is not None and len(args.inertia) not in (3, 9):
        raise ReplayError(f"--inertia: give 3 principal moments or 9 tensor numbers, got "
                          f"{len(args.inertia)}")
    if args.through_node and not (args.node_timeout > 0.0):
        raise ReplayError("--node-timeout must be > 0 s")
    notes: list[str] = []
    with StagedOutputs(inputs=[args.bag]) as staged:
        report_dir = (staged.add(args.report, flag="--report", kind="report")
                      if args.report else None)
        with open_bag(args.bag) as source:
            if source.message_count == 0 or sum(source.counts.values()) == 0:
                raise ReplayError(f"bag {source.path} is empty: it holds no messages")
            topics = select_topics(source.topics, imu=args.imu_topic,
                                   torque=args.torque_topic, truth=args.truth_topic,
                                   serialization=source.serialization)
            notes.extend(topics.notes)
            if source.counts.get(topics.imu, 0) == 0:
                raise ReplayError(f"topic {topics.imu} has no messages in bag {source.path}")
            config = build_config(params=params, inertia=args.inertia,
                                  bag_custom=source.custom, horizons=horizons, notes=notes)
            if topics.torque is None:
                notes.append("no torque topic: replaying with zero torque")
            if topics.truth is None:
                notes.append("no truth topic: scoring rates against later IMU measurements")
            output = (OutputBag(args.write_bag, source, force=args.force, notes=notes,
                                config=config, staged=staged)
                      if args.write_bag else None)
            wanted = (source.counts if output is not None else
                      {t: source.counts.get(t, 0) for t in topics.as_dict().values() if t})
            progress = Progress(sum(wanted.values()), label="replay")
            try:
                result: ReplayResult
                if args.through_node:
                    from attitude_predictor.bag.through_node import replay_through_node

                    result = replay_through_node(source, topics, config, horizons=horizons,
                                                 output=output, progress=progress,
                                                 timeout=args.node_timeout)
                else:
                    result = replay_offline(source, topics, config, horizons=horizons,
                                            output=output, progress=progress)
                refused = imu_rejection_error(topics.imu, result.messages[topics.imu])
                if refused is not None:
                    raise ReplayError(refused)
            except BaseException:
                progress.close()
                if output is not None:
                    output.abort()
                raise
            progress.close()
            scores = result.scorer.score(result.reference)
            if output is not None:
                output.commit()
            storage, bag_path = source.storage, str(source.path)
        reference_kind = "truth" if result.reference_kind == "truth" else "later IMU rates"
        series = ReportSeries(scores=scores, reference=result.reference,
                              spin_axis=result.first_axis, origin=result.origin,
                              reference_kind=reference_kind)
        report = build_report(
            bag=bag_path, storage=storage, mode=result.mode, reference=result.reference_kind,
            topics=topics.as_dict(), messages=result.messages,
            predictor=result.config.as_parameters(), scores=scores,
            forecasts=result.scorer.forecasts,
            plots=plot_names(series) if args.report else (),
            topics_used=topics.used(source.topics))
        if report_dir is not None:
            write_report_files(report_dir, report, series)
        staged.commit()
    for note in notes:  # after success only: an error is one line
        print(f"{_PROG}: note: {note}", file=sys.stderr)
    print(format_summary(report))
    if args.report:
        print(f"report written to {args.report}")
    if args.write_bag:
        print(f"bag with the predictor's outputs written to {args.write_bag}")
    if result.scorer.forecasts == 0:
        print(f"{_PROG}: warning: no forecast was made", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the replay; one line on stderr and exit code 2 for any input or output error."""
    try:
        with termination_as_interrupt():
            return _replay(args)
    except (KeyboardInterrupt, Exception) as exc:  # never a traceback; say what broke
        if was_interrupted(exc):
            print(f"{_PROG}: interrupted; nothing was written", file=sys.stderr)
            return 130
        text = " ".join(str(exc).split())
        if isinstance(exc, (ReplayError, ReportError, StagingError)):
            print(f"{_PROG}: error: {text}", file=sys.stderr)
            return 2
        print(f"{_PROG}: error: unexpected {type(exc).__name__}: {text}", file=sys.stderr)
        return 1
