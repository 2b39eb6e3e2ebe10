"""The replay report: ``report.json``, ``report.md``, PNG plots, and the stdout table.

``report.json`` keys (stable): ``bag`` (path), ``storage``, ``messages`` (per topic
``{count, accepted, rejected: {reason: count}}``, reasons as in ``/diagnostics``),
``predictor`` (the parameters used), ``horizons`` (a list of ``{horizon_s, samples,
attitude_error_rms_rad, attitude_error_max_rad, rate_error_rms_rad_s,
rate_error_max_rad_s, spin_rate_error_max_rad_s, attitude_nees_mean, rate_nees_mean}``;
attitude keys ``null`` without attitude truth, every error ``null`` for a horizon with no
sample; the NEES means (3 dof, of the reference about the forecast with the forecast
covariance: about 3 when the covariance is right) ``null`` when the forecasts carry no
covariance, e.g. through the node), plus ``mode``
(``offline`` or ``through_node``), ``reference`` (``truth`` or ``imu``), ``topics``
(the topics used, role -> name or null), ``topics_used`` (role -> ``{topic, type,
chosen_by}``: how each was chosen), ``forecasts`` (how many were scored) and ``plots``
(file names).
Non-finite parameter values are written as the strings ``"inf"``, ``"-inf"``, ``"nan"``
so the file is strict JSON.

The folder is staged (:mod:`attitude_predictor.bag.staging`): written beside ``DIR``
and put in place once complete, with the marker file
:data:`~attitude_predictor.bag.staging.REPORT_MARKER`; an existing report folder of
this tool is replaced whole, any other non-empty folder is refused. If writing fails,
nothing of this run is left.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from attitude_predictor.bag.staging import StagedOutputs, StagingError
from attitude_predictor.evaluation.scoring import HorizonScore, Reference

__all__ = [
    "ATTITUDE_PLOT",
    "JSON_NAME",
    "MD_NAME",
    "RATE_PLOT",
    "SPIN_PLOT",
    "ReportError",
    "ReportSeries",
    "build_report",
    "format_markdown",
    "format_summary",
    "write_report",
    "write_report_files",
]

JSON_NAME = "report.json"
MD_NAME = "report.md"
ATTITUDE_PLOT = "attitude_error.png"
RATE_PLOT = "rate_error.png"
SPIN_PLOT = "spin_rate.png"


class ReportError(OSError):
    """The report could not be written (nothing of it was left behind)."""


@dataclass(frozen=True)
class ReportSeries:
    """What the plots need: the scores, the reference, its spin axis, the time origin."""

    scores: Sequence[HorizonScore]
    reference: Reference
    spin_axis: np.ndarray[Any, np.dtype[np.float64]] | None
    origin: float
    reference_kind: str


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, np.generic):
        return _json_value(value.item())
    return value


def build_report(*, bag: str, storage: str, mode: str, reference: str,
                 topics: Mapping[str, str | None], messages: Mapping[str, Any],
                 predictor: Mapping[str, Any], scores: Sequence[HorizonScore],
                 forecasts: int, plots: Sequence[str] = (),
                 topics_used: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The report object (JSON-ready)."""
    used = dict(topics_used) if topics_used is not None else {
        role: {"topic": topic, "type": None, "chosen_by": ""} for role, topic in topics.items()}
    report = {
        "bag": bag,
        "storage": storage,
        "mode": mode,
        "reference": reference,
        "topics": dict(topics),
        "topics_used": used,
        "messages": dict(messages),
        "predictor": dict(predictor),
        "forecasts": forecasts,
        "horizons": [s.summary() for s in scores],
        "plots": list(plots),
    }
    return dict(_json_value(report))


def _fmt(value: Any, spec: str = ".3e") -> str:
    return "-" if value is None else format(value, spec)


_COLUMNS = (("horizon s", "horizon_s", "g"), ("samples", "samples", "d"),
            ("att rms rad", "attitude_error_rms_rad", ".3e"),
            ("att max rad", "attitude_error_max_rad", ".3e"),
            ("rate rms rad/s", "rate_error_rms_rad_s", ".3e"),
            ("rate max rad/s", "rate_error_max_rad_s", ".3e"),
            ("spin max rad/s", "spin_rate_error_max_rad_s", ".3e"))


def format_summary(report: Mapping[str, Any]) -> str:
    """The table printed to stdout."""
    widths = [max(len(title), 10) for title, _, _ in _COLUMNS]
    lines = ["  ".join(title.rjust(w) for (title, _, _), w in zip(_COLUMNS, widths,
                                                                   strict=True))]
    for row in report["horizons"]:
        lines.append("  ".join(_fmt(row[key], spec).rjust(w)
                               for (_, key, spec), w in zip(_COLUMNS, widths, strict=True)))
    against = "truth" if report["reference"] == "truth" else "later IMU rates (no truth topic)"
    lines.append(f"{report['forecasts']} forecasts scored against {against}; "
                 f"mode {report['mode']}")
    used = report.get("topics_used") or {}
    if used:
        lines.append("topics used: " + ", ".join(
            f"{role} {entry.get('topic') or 'none'} ({entry.get('chosen_by') or '-'})"
            for role, entry in used.items()))
    return "\n".join(lines)


def format_markdown(report: Mapping[str, Any]) -> str:
    """``report.md``."""
    out = [f"# Replay report: `{report['bag']}`", "",
           f"- storage: {report['storage']}", f"- mode: {report['mode']}",
           f"- scored against: {report['reference']}",
           f"- forecasts scored: {report['forecasts']}", "", "## Topics", "",
           "| role | topic | count | accepted | rejected |", "| --- | --- | --- | --- | --- |"]
    for role, topic in report["topics"].items():
        entry = report["messages"].get(topic) if topic else None
        if entry is None:
            out.append(f"| {role} | {topic or '-'} | - | - | - |")
            continue
        rejected = ", ".join(f"{k}: {v}" for k, v in entry["rejected"].items()) or "none"
        out.append(f"| {role} | `{topic}` | {entry['count']} | {entry['accepted']} | "
                   f"{rejected} |")
    out += ["", "## Forecast error", "",
            "| " + " | ".join(title for title, _, _ in _COLUMNS) + " |",
            "|" + " --- |" * len(_COLUMNS)]
    for row in report["horizons"]:
        out.append("| " + " | ".join(_fmt(row[key], spec) for _, key, spec in _COLUMNS) + " |")
    if report["plots"]:
        out += ["", "## Plots", ""]
        out += [f"![{name}]({name})" for name in report["plots"]]
    out += ["", "## Predictor parameters", "", "| parameter | value |", "| --- | --- |"]
    out += [f"| {k} | `{json.dumps(v)}` |" for k, v in report["predictor"].items()]
    return "\n".join(out) + "\n"


def plot_names(series: ReportSeries) -> list[str]:
    names = [ATTITUDE_PLOT] if any(s.has_attitude for s in series.scores) else []
    return [*names, RATE_PLOT, SPIN_PLOT]


def _plots(folder: Path, series: ReportSeries) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    def error_plot(name: str, attr: str, ylabel: str, title: str) -> None:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plotted = False
        for s in series.scores:
            values = np.asarray(getattr(s, attr), dtype=np.float64)
            if values.size:
                ax.plot(s.target_times - series.origin, values, ".-", ms=3, lw=0.8,
                        label=f"{s.horizon_s:g} s ahead")
                plotted = True
        if plotted:
            ax.legend()
            positive = [np.asarray(getattr(s, attr)) for s in series.scores if getattr(s, attr)]
            if positive and all(np.all(v > 0) for v in positive):
                ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no forecast could be scored", ha="center",
                    transform=ax.transAxes)
        ax.set_xlabel(f"time of the forecast target since {series.origin:.3f} s (bag time), s")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / name, dpi=100)
        plt.close(fig)

    if any(s.has_attitude for s in series.scores):
        error_plot(ATTITUDE_PLOT, "attitude_error", "attitude error, rad",
                   "Attitude error (angle of q_true^-1 q_pred) per horizon")
    error_plot(RATE_PLOT, "rate_error", "body-rate error, rad/s",
               f"Body-rate error against {series.reference_kind} per horizon")

    fig, ax = plt.subplots(figsize=(8, 4.5))
    ref = series.reference
    if series.spin_axis is not None and len(ref):
        ax.plot(ref.times - series.origin, ref.omega @ series.spin_axis, "k-", lw=1.0,
                label=f"{series.reference_kind}")
    for s in series.scores:
        if s.samples:
            ax.plot(s.target_times - series.origin, s.predicted_spin_rate, ".", ms=3,
                    label=f"forecast {s.horizon_s:g} s ahead")
    ax.set_xlabel(f"time since {series.origin:.3f} s (bag time), s")
    ax.set_ylabel("spin rate, rad/s")
    ax.set_title("Spin-rate forecast against " + series.reference_kind)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    fig.savefig(folder / SPIN_PLOT, dpi=100)
    plt.close(fig)


def write_report_files(folder: str | Path, report: Mapping[str, Any],
                       series: ReportSeries | None) -> None:
    """Write ``report.json``, ``report.md`` and the plots into the (staged) ``folder``.

    Raises :class:`ReportError`."""
    out = Path(folder)
    try:
        (out / JSON_NAME).write_text(
            json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        (out / MD_NAME).write_text(format_markdown(report), encoding="utf-8")
        if series is not None:
            _plots(out, series)
    except Exception as exc:
        raise ReportError(f"cannot write the report: {' '.join(str(exc).split())}; "
                          "no report was written") from None


def write_report(directory: str | Path, report: Mapping[str, Any],
                 series: ReportSeries | None) -> Path:
    """Write ``report.json``, ``report.md`` and the plots as folder ``directory``.

    Raises :class:`ReportError` (with nothing of this report left behind)."""
    out = Path(directory)
    with StagedOutputs() as staged:
        try:
            folder = staged.add(out, flag="report folder", kind="report")
        except StagingError as exc:
            raise ReportError(str(exc)) from None
        write_report_files(folder, report, series)
        try:
            staged.commit()
        except StagingError as exc:
            raise ReportError(str(exc)) from None
    return out
