"""The report of a dispersion run: ``report.json``, ``samples.npz`` and PNG plots.

``report.json``: ``scenario``, ``samples``, ``seed``, ``workers``, ``method``,
``samples_per_s`` (chunks submitted to last result, cluster start-up excluded),
``fallbacks`` (samples with any segment not computed by the requested method),
``rejected_draws``, ``recomputed_chunks``, ``outcomes`` (per outcome: ``mean``, ``std``,
``percentiles`` keyed "0.1" .. "99.9"; NaN samples, e.g. no limit crossing, left out,
their count in ``nan_samples``) and ``limit_crossing`` (``probability`` with its 95 %
Wilson interval ``ci_low``, ``ci_high``; only with a ``spin_rate_limit``),
``failed_samples`` and ``failed_sample_indices`` (samples whose propagation raised, e.g.
a numerical fallback out of steps: NaN outcomes, ``method_used`` "failed", the message
in ``samples.npz``'s ``failure``; the run goes on).
Plots: ``hist_<outcome>.png`` for every outcome and ``scatter_<main outcome>.png``, the
two inputs of largest absolute Spearman rank correlation with the main outcome
against it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.dispersion.outcomes import OUTCOMES
from attitude_predictor.dispersion.run import DispersionRun

__all__ = ["PERCENTILES", "input_columns", "rank_correlations", "summary", "wilson_interval",
           "write_report"]

PERCENTILES = ("0.1", "1", "5", "50", "95", "99", "99.9")
_Z95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = _Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for the default z)."""
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def _stats(values: NDArray[np.float64]) -> dict[str, Any]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"mean": None, "std": None, "percentiles": {k: None for k in PERCENTILES},
                "nan_samples": int(values.size)}
    return {"mean": float(finite.mean()), "std": float(finite.std(ddof=1)) if finite.size > 1
            else 0.0,
            "percentiles": {k: float(np.percentile(finite, float(k))) for k in PERCENTILES},
            "nan_samples": int(values.size - finite.size)}


def summary(run: DispersionRun, *, scenario_path: str | None = None) -> dict[str, Any]:
    report: dict[str, Any] = {
        "scenario": scenario_path or run.scenario, "samples": run.samples, "seed": run.seed,
        "workers": run.workers, "method": run.method, "samples_per_s": run.samples_per_s,
        "fallbacks": run.fallbacks, "rejected_draws": run.rejected_draws,
        "recomputed_chunks": run.recomputed_chunks,
        "outcomes": {name: _stats(run.outcomes[name]) for name in OUTCOMES},
        "chunks": run.chunks, "elapsed_s": run.elapsed_s,
        "methods_used": {str(m): int(c) for m, c in zip(
            *np.unique(run.method_used, return_counts=True), strict=True)},
        "eps_max_over_samples": (float(np.nanmax(run.eps)) if np.any(np.isfinite(run.eps))
                                 else None),
        "failed_samples": run.failed_samples,
        "failed_sample_indices": [int(i) for i in np.flatnonzero(
            run.failures != "")] if run.failures is not None else [],
    }
    if run.limit is not None:
        crossed = int(np.count_nonzero(np.isfinite(run.outcomes["limit_crossing_time_s"])))
        low, high = wilson_interval(crossed, run.samples)
        report["limit_crossing"] = {"probability": crossed / run.samples, "ci_low": low,
                                    "ci_high": high, "crossings": crossed,
                                    "min": run.limit.minimum, "max": run.limit.maximum}
    return report


def input_columns(run: DispersionRun) -> dict[str, NDArray[np.float64]]:
    """Scalar inputs per sample (those that vary): moments, rates, attitude, torques."""
    cols: dict[str, NDArray[np.float64]] = {}
    moments = run.inputs["principal_moments"]
    for k in range(3):
        cols[f"principal_moment_{k + 1}_kg_m2"] = moments[:, k]
    for k, axis in enumerate("xyz"):
        cols[f"omega0_{axis}_rad_s"] = run.inputs["omega0"][:, k]
        cols[f"q0_{axis}"] = run.inputs["q0"][:, k]
    torque = run.inputs["schedule_torque"]
    for e in range(torque.shape[1]):
        cols[f"torque_{e}_magnitude_n_m"] = np.linalg.norm(torque[:, e], axis=1)
        for k, axis in enumerate("xyz"):
            cols[f"torque_{e}_{axis}_n_m"] = torque[:, e, k]
        cols[f"torque_{e}_t_s"] = run.inputs["schedule_t"][:, e]
    return {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()
            if np.ptp(v) > 1e-12 * max(float(np.max(np.abs(v))), 1e-300)}


def _ranks(values: NDArray[np.float64]) -> NDArray[np.float64]:
    order = np.argsort(values, kind="stable")
    ranks = np.empty(len(values))
    ranks[order] = np.arange(len(values), dtype=np.float64)
    return ranks


def rank_correlations(run: DispersionRun, main: str) -> dict[str, float]:
    """Spearman rank correlation of every varying input with outcome ``main``."""
    y = run.outcomes[main]
    keep = np.isfinite(y)
    out: dict[str, float] = {}
    if keep.sum() < 3 or np.ptp(y[keep]) == 0:
        return out
    ry = _ranks(y[keep])
    for name, x in input_columns(run).items():
        rx = _ranks(x[keep])
        out[name] = float(np.corrcoef(rx, ry)[0, 1])
    return out


def write_report(run: DispersionRun, directory: str | Path, *, main_outcome: str,
                 scenario_path: str | None = None, plots: bool = True) -> dict[str, Any]:
    """Write report.json, samples.npz and (``plots``) the PNGs; return the report."""
    if main_outcome not in OUTCOMES:
        raise ValueError(f"main outcome must be one of {', '.join(OUTCOMES)}, "
                         f"got {main_outcome!r}")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    report = summary(run, scenario_path=scenario_path)
    correlations = rank_correlations(run, main_outcome)
    top = sorted(correlations, key=lambda k: -abs(correlations[k]))[:2]
    report["main_outcome"] = main_outcome
    report["rank_correlations"] = {k: correlations[k] for k in top}
    with open(out / "report.json", "w", encoding="utf-8") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
    arrays: dict[str, Any] = {**run.inputs, **run.outcomes, "method_used": run.method_used,
                              "eps": run.eps}
    if run.failures is not None:
        arrays["failure"] = run.failures
    np.savez_compressed(out / "samples.npz", **arrays)
    if plots:
        _plots(run, out, main_outcome, top)
    return report


def _plots(run: DispersionRun, out: Path, main: str, top: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title = f"{run.scenario}: {run.samples} samples, {run.method}"
    for name in OUTCOMES:
        values = run.outcomes[name]
        finite = values[np.isfinite(values)]
        fig, ax = plt.subplots(figsize=(6, 4))
        if finite.size:
            ax.hist(finite, bins=min(60, max(10, int(math.sqrt(finite.size)))))
        else:
            ax.text(0.5, 0.5, "no finite values (e.g. no limit crossing)", ha="center",
                    transform=ax.transAxes)
        ax.set_xlabel(name)
        ax.set_ylabel("samples")
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(out / f"hist_{name}.png", dpi=100)
        plt.close(fig)
    columns = input_columns(run)
    fig, axes = plt.subplots(1, max(len(top), 1), figsize=(5 * max(len(top), 1), 4),
                             squeeze=False)
    for ax, name in zip(axes[0], top, strict=False):
        ax.scatter(columns[name], run.outcomes[main], s=3, alpha=0.4)
        ax.set_xlabel(name)
        ax.set_ylabel(main)
        corr = rank_correlations(run, main)[name]
        ax.set_title(f"Spearman rho = {corr:+.2f}", fontsize=9)
    if not top:
        axes[0][0].text(0.5, 0.5, "no varying input", ha="center",
                        transform=axes[0][0].transAxes)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"scatter_{main}.png", dpi=100)
    plt.close(fig)
