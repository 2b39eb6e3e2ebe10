"""Reproduce the paper's Table 1 (GEOS-1 spin-down by rate coupling); Table 2 (HIPPARCOS)
lives in :mod:`.paper_table2`, whose :func:`table2_optimum` is re-exported here.

For each manoeuvre of the scenario's ``variants``: the spin change of eq. (45),
``Delta w_z = J Tx Ty t / Omega^2`` with ``J = (Iy-Ix)/(Iz (Iz-Ix)(Iz-Iy))`` (docs/derivation.md),
beside the spin change from the perturbation solution and from the numerical
integration. The spin change is the mean spin rate over the last nutation period of
the burn minus the initial spin rate; the mean is the spin angle gained over that
period divided by its length, so it is exact for both propagators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
from attitude_predictor.core.propagation import Propagator
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.evaluation.paper_table2 import Table2Optimum, table2_optimum

__all__ = ["PAPER_TABLE_1", "SpinChange", "Table2Optimum", "format_table", "spin_change",
           "spin_change_table", "table2_optimum"]

RPM = 60.0 / (2.0 * math.pi)
# A spin change below this fraction of the spin rate is zero: the numerical reference
# integrates to rtol 1e-11 (core.reference), so 1e-9 of the spin is far above its noise
# (a torque-free burn without nutation gives 1e-15) and far below any real change.
ZERO_CHANGE_RELATIVE = 1e-9

# Table 1 of the paper: (duration s, initial spin rpm) -> printed columns, rpm.
PAPER_TABLE_1 = {
    (82.0, 10.97): {"actual": -0.61, "eq45": -0.67, "computed": -0.61, "analytical": -0.72},
    (181.0, 11.00): {"actual": -1.47, "eq45": -1.47, "computed": -1.50, "analytical": -1.73},
}


@dataclass(frozen=True)
class SpinChange:
    name: str
    duration_s: float
    initial_spin_rpm: float
    inertia_parameter_j: float  # (kg m^2)^-2
    eq45_rpm: float
    perturbation_rpm: float
    numerical_rpm: float
    eps: float
    method_used: str

    @property
    def relative_difference(self) -> float | None:
        """(perturbation - numerical) / numerical; None where the numerical spin change is
        zero to the integration's tolerance (a torque-free burn without nutation), so that
        no relative difference means anything."""
        if abs(self.numerical_rpm) <= ZERO_CHANGE_RELATIVE * abs(self.initial_spin_rpm):
            return None
        return (self.perturbation_rpm - self.numerical_rpm) / self.numerical_rpm


def _mean_spin_change(propagator: Propagator, scenario: Scenario, period: float
                      ) -> tuple[float, float, str]:
    """Mean spin rate over the last ``period`` s of the burn minus the initial spin rate."""
    start = max(scenario.duration - period, 0.0)
    result = propagator.propagate(scenario.initial_rates, scenario.initial_attitude,
                                  list(scenario.torque_schedule), [0.0, start, scenario.duration])
    mean = (result.spin_angle[2] - result.spin_angle[1]) / (scenario.duration - start)
    return float(mean - result.spin_rate[0]), result.eps, result.method_used


def spin_change(scenario: Scenario, *, attitude_order: int = 2) -> SpinChange:
    """Spin change of one burn (the scenario's duration, its first torque)."""
    perturbation = Propagator(scenario.inertia, spin_axis=scenario.spin_axis,
                              attitude_order=attitude_order)
    numerical = Propagator(scenario.inertia, spin_axis=scenario.spin_axis, method="numerical")
    frame = perturbation.frame_for(scenario.initial_rates)
    ix, iy, iz = (float(m) for m in frame.moments)
    j = (iy - ix) / (iz * (iz - ix) * (iz - iy))  # eq. (45), corrected (docs/derivation.md)
    torque = frame.vector_to_paper(scenario.torque_at(0.0))
    spin = float(frame.vector_to_paper(scenario.initial_rates)[2])
    eq45 = j * torque[0] * torque[1] * scenario.duration / spin**2  # eq. (45)
    # nutation period at the end of the burn, from the predicted final spin rate
    end = perturbation.propagate(scenario.initial_rates, scenario.initial_attitude,
                                 list(scenario.torque_schedule), [scenario.duration])
    period = float(nutation_period(nutation_ratio(ix, iy, iz), abs(float(end.spin_rate[-1]))))
    d_pert, eps, method = _mean_spin_change(perturbation, scenario, period)
    d_num, _, _ = _mean_spin_change(numerical, scenario, period)
    return SpinChange(
        name=scenario.name, duration_s=scenario.duration, initial_spin_rpm=spin * RPM,
        inertia_parameter_j=j, eq45_rpm=eq45 * RPM, perturbation_rpm=d_pert * RPM,
        numerical_rpm=d_num * RPM, eps=eps, method_used=method)


def spin_change_table(scenario: Scenario) -> list[SpinChange]:
    """One row per variant (the base scenario alone if it has none)."""
    cases = list(scenario.variants.values()) or [scenario]
    return [spin_change(case) for case in cases]


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}"


def format_table(rows: list[SpinChange]) -> str:
    lines = [
        "GEOS-1 spin change during axial thrust (van der Ha 1985, Table 1), rpm",
        f"{'manoeuvre':<13} {'duration s':>10} {'spin rpm':>9} {'Eq.45':>7} "
        f"{'pert.':>8} {'numer.':>8} {'diff %':>7} {'eps':>6} | paper: Eq.45 comp. anal. act.",
    ]
    for r in rows:
        paper = PAPER_TABLE_1.get((round(r.duration_s, 1), round(r.initial_spin_rpm, 2)))
        ref = (f"{paper['eq45']:6.2f} {paper['computed']:5.2f} {paper['analytical']:5.2f} "
               f"{paper['actual']:5.2f}") if paper else "-"
        lines.append(
            f"{r.name:<13} {r.duration_s:>10.1f} {r.initial_spin_rpm:>9.2f} {r.eq45_rpm:>7.2f} "
            f"{r.perturbation_rpm:>8.3f} {r.numerical_rpm:>8.3f} "
            f"{_percent(r.relative_difference):>7} {r.eps:>6.3f} |       {ref}")
    if any(r.relative_difference is None for r in rows):
        lines.append("diff % n/a: the numerical spin change is zero (to 1e-9 of the spin "
                     "rate), so there is no relative difference; compare the columns.")
    if rows:
        lines.append(f"J = {rows[0].inertia_parameter_j:.4e} (kg m^2)^-2; spin change = mean "
                     "spin rate over the last nutation period of the burn minus the initial.")
    return "\n".join(lines)
