"""Reproduce the paper's Table 2 (HIPPARCOS field-of-view shift) and recover the inertia.

Set-up (van der Ha 1985, Sec. 4.2), read from ``config/scenarios/hipparcos_init.yaml``:
scan about the body z axis (the minor axis) at the scenario's initial z rate
(168.75 deg/h), a torque of the scenario's magnitude (11 micro-N m) in the equatorial
plane at ``alpha`` from the x axis (the bisector of the two fields of view), the
inertial frame aligned with the body at t = 0, and the shift after one basic-angle scan,
t1 = the scenario's duration (20.6 min), as eq. (46) defines it::

    Delta = 2 {c (beta delta - alpha gamma) - s (alpha beta + gamma delta)},  c, s = cos, sin 29 deg

with the Euler parameters (alpha, beta, gamma, delta) = (w, x, y, z) of the body-to-inertial
quaternion, i.e. Delta is the inertial z component of the following field of view
(body direction (c, -s, 0)) at t1. The paper gives no inertia: :func:`fit_inertia`
recovers the three principal moments from the 30 printed entries by least squares
through :func:`~attitude_predictor.core.propagation.propagate`. :class:`Conventions`
names the three conventions the text leaves open; the fit decides between them (a wrong
one does not fit, see :func:`convention_residuals`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize_scalar

from attitude_predictor.core.propagation import propagate
from attitude_predictor.core.rigid_body import InertiaError
from attitude_predictor.core.scenario import Scenario

__all__ = [
    "ALPHAS_DEG",
    "DEFAULT_STARTS",
    "HALF_BASIC_ANGLE_DEG",
    "PAPER_OPTIMUM_ALPHA_DEG",
    "PAPER_OPTIMUM_WORST_SHIFT_ARCMIN",
    "PAPER_TABLE_2",
    "RATE_ROWS_DEG_H",
    "ROUNDING_RMS_ARCMIN",
    "Conventions",
    "HipparcosSetup",
    "InertiaFit",
    "StartResult",
    "Table2",
    "Table2Optimum",
    "convention_residuals",
    "fit_inertia",
    "format_table2",
    "fov_shift",
    "setup_from_scenario",
    "shift_table",
    "table2",
    "table2_json",
    "table2_optimum",
]

FloatArray = NDArray[np.float64]
Method = Literal["perturbation", "numerical"]

ARCMIN = 180.0 / math.pi * 60.0  # arcmin per rad
DEG_H = math.pi / 180.0 / 3600.0  # rad/s per deg/h
HALF_BASIC_ANGLE_DEG = 29.0  # eq. (46): half the 58 deg basic angle
ALPHAS_DEG = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0)
RATE_ROWS_DEG_H = ((0.0, 0.0), (2.0, 1.0), (-2.0, 1.0), (2.0, -1.0), (-2.0, -1.0))
# Table 2 of the paper: shift Delta in arcmin, rows RATE_ROWS_DEG_H, columns ALPHAS_DEG.
PAPER_TABLE_2 = (
    (26.0, 15.0, 2.0, -10.0, -22.0, -33.0),
    (8.0, -3.0, -16.0, -28.0, -40.0, -51.0),
    (4.0, -7.0, -20.0, -32.0, -44.0, -55.0),
    (48.0, 36.0, 24.0, 12.0, 0.0, -11.0),
    (44.0, 32.0, 20.0, 8.0, -4.0, -15.0),
)
PAPER_OPTIMUM_ALPHA_DEG = -8.0  # "around -8 deg"
PAPER_OPTIMUM_WORST_SHIFT_ARCMIN = 22.0  # "about 22 arcmin"
# The printed entries are whole arcmin: rounding error uniform on +-0.5, rms 1/sqrt(12).
ROUNDING_RMS_ARCMIN = 1.0 / math.sqrt(12.0)
# Starting points of the fit, kg m^2 (Ix, Iy, Iz): spread over a factor 5 in scale and
# over both orders of Ix, Iy; each must stay a minor-axis (Iz smallest) body.
DEFAULT_STARTS = ((1500.0, 1700.0, 1100.0), (200.0, 300.0, 150.0), (600.0, 400.0, 300.0))


@dataclass(frozen=True)
class Conventions:
    """The three conventions the paper leaves to the reader.

    ``scan_sign``: +1 scan about +z (the body turns from x towards y), -1 about -z.
    ``alpha_sign``: +1 torque direction (cos a, sin a, 0), -1 (cos a, -sin a, 0).
    ``euler``: which quaternion components are (alpha, beta, gamma, delta) in eq. (46):
    ``"hamilton"`` (w, x, y, z) of the body-to-inertial quaternion (eq. 30, 33);
    ``"conjugate"`` those of the inertial-to-body one; ``"scalar_last"`` (x, y, z, w).
    """

    scan_sign: int = 1
    alpha_sign: int = 1
    euler: Literal["hamilton", "conjugate", "scalar_last"] = "hamilton"

    def label(self) -> str:
        return (f"scan {'+z' if self.scan_sign > 0 else '-z'}, "
                f"alpha {'from x towards +y' if self.alpha_sign > 0 else 'from x towards -y'}, "
                f"Euler parameters {self.euler}")


PAPER_CONVENTIONS = Conventions()


@dataclass(frozen=True)
class HipparcosSetup:
    """Scan rate (rad/s), torque magnitude (N m), t1 (s) and a starting inertia."""

    scan_rate: float
    torque_magnitude: float
    t1: float
    inertia: tuple[float, float, float]


def setup_from_scenario(scenario: Scenario) -> HipparcosSetup:
    """The set-up from the HIPPARCOS scenario: z rate, first torque's magnitude, duration."""
    if len(scenario.inertia) != 3:
        raise ValueError(f"{scenario.name}: Table 2 needs 3 principal moments as inertia "
                         f"(the paper's body frame), got {len(scenario.inertia)} numbers")
    magnitude = float(np.linalg.norm(scenario.torque_at(0.0)))
    if not (scenario.initial_rates[2] > 0 and magnitude > 0):
        raise ValueError(f"{scenario.name}: Table 2 needs a positive scan rate about z "
                         "(initial_rates[2]) and a non-zero torque at t = 0")
    ix, iy, iz = (float(v) for v in scenario.inertia)
    return HipparcosSetup(scan_rate=float(scenario.initial_rates[2]),
                          torque_magnitude=magnitude, t1=scenario.duration,
                          inertia=(ix, iy, iz))


def fov_shift(quaternion: Sequence[float], *, conventions: Conventions = PAPER_CONVENTIONS
              ) -> float:
    """Eq. (46): the shift Delta (rad) from a body-to-inertial quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quaternion)
    if conventions.euler == "conjugate":
        x, y, z = -x, -y, -z
    if conventions.euler == "scalar_last":
        a, b, g, d = x, y, z, w
    else:
        a, b, g, d = w, x, y, z
    c = math.cos(math.radians(HALF_BASIC_ANGLE_DEG))
    s = math.sin(math.radians(HALF_BASIC_ANGLE_DEG))
    return 2.0 * (c * (b * d - a * g) - s * (a * b + g * d))  # eq. (46)


def _shift(inertia: Sequence[float], rates_deg_h: tuple[float, float], alpha_deg: float, *,
           setup: HipparcosSetup, method: Method, conventions: Conventions) -> float:
    """One entry, arcmin."""
    a = math.radians(conventions.alpha_sign * alpha_deg)
    torque = setup.torque_magnitude * np.array([math.cos(a), math.sin(a), 0.0])
    omega0 = (rates_deg_h[0] * DEG_H, rates_deg_h[1] * DEG_H,
              conventions.scan_sign * setup.scan_rate)
    result = propagate(list(inertia), omega0, (0.0, 0.0, 0.0, 1.0), torque, [0.0, setup.t1],
                       method=method, spin_axis="z")
    return fov_shift(result.quaternion[-1], conventions=conventions) * ARCMIN


def shift_table(inertia: Sequence[float], *, setup: HipparcosSetup,
                alphas_deg: Sequence[float] = ALPHAS_DEG,
                rows_deg_h: Sequence[tuple[float, float]] = RATE_ROWS_DEG_H,
                method: Method = "numerical",
                conventions: Conventions = PAPER_CONVENTIONS) -> FloatArray:
    """Delta in arcmin, one row per initial (wx, wy) in deg/h, one column per alpha."""
    return np.array([[_shift(inertia, row, alpha, setup=setup, method=method,
                             conventions=conventions) for alpha in alphas_deg]
                     for row in rows_deg_h])


@dataclass(frozen=True)
class StartResult:
    start: tuple[float, float, float]
    inertia: tuple[float, float, float]
    residual_rms_arcmin: float
    evaluations: int
    seconds: float


@dataclass(frozen=True)
class InertiaFit:
    """The least-squares inertia and its 1-sigma; every start's end point."""

    inertia: tuple[float, float, float]
    stddev: tuple[float, float, float]
    residual_rms_arcmin: float
    method: str
    conventions: Conventions
    starts: tuple[StartResult, ...]
    same_minimum: bool
    seconds: float

    @property
    def evaluations(self) -> int:
        """Table evaluations (30 propagations each) over all starts."""
        return sum(s.evaluations for s in self.starts)


_INVALID_RESIDUAL = 1e3  # arcmin: a body the fit may not enter (not a minor-axis body)


def _residuals(inertia: Sequence[float], *, setup: HipparcosSetup, method: Method,
               conventions: Conventions) -> FloatArray:
    table = shift_table(inertia, setup=setup, method=method, conventions=conventions)
    residual: FloatArray = (table - np.array(PAPER_TABLE_2)).ravel()
    return residual


def _inertia(p: FloatArray) -> FloatArray:
    """Fit parameters -> (Ix, Iy, Iz): p = log(Iz, Ix - Iz, Iy - Iz), so that every
    step stays a minor-axis body (the paper: HIPPARCOS scans about its minor axis)."""
    iz = math.exp(p[0])
    return np.array([iz + math.exp(p[1]), iz + math.exp(p[2]), iz])


def _fit_one(start: Sequence[float], *, setup: HipparcosSetup, method: Method,
             conventions: Conventions) -> StartResult:
    ix0, iy0, iz0 = (float(v) for v in start)
    if not (0 < iz0 < min(ix0, iy0)):
        raise ValueError(f"starting inertia {tuple(start)} must be a minor-axis body "
                         "(0 < Iz < Ix, Iy)")
    calls = 0

    def residuals(p: FloatArray) -> FloatArray:
        nonlocal calls
        calls += 1
        try:
            return _residuals(_inertia(p).tolist(), setup=setup, method=method,
                              conventions=conventions)
        except InertiaError:  # outside the triangle inequality: a wall the fit turns back at
            return np.full(len(PAPER_TABLE_2) * len(ALPHAS_DEG), _INVALID_RESIDUAL)

    began = time.perf_counter()
    # log parameters: scale-free steps; the relative step 1e-5 keeps the finite-difference
    # error (~1e-10 relative) far below the 0.29 arcmin rounding
    solution = least_squares(residuals, np.log([iz0, ix0 - iz0, iy0 - iz0]),
                             diff_step=1e-5, xtol=1e-10, ftol=1e-10)
    ix, iy, iz = (float(v) for v in _inertia(solution.x))
    return StartResult(start=(ix0, iy0, iz0), inertia=(ix, iy, iz),
                       residual_rms_arcmin=float(np.sqrt(np.mean(solution.fun**2))),
                       evaluations=calls, seconds=time.perf_counter() - began)


def _jacobian(inertia: Sequence[float], *, setup: HipparcosSetup, method: Method,
              conventions: Conventions, step: float = 1e-4) -> FloatArray:
    """d residual / d (Ix, Iy, Iz), central differences (relative step ``step``)."""
    base = np.asarray(inertia, dtype=float)
    columns = []
    for k in range(3):
        h = step * base[k]
        up, down = base.copy(), base.copy()
        up[k] += h
        down[k] -= h
        columns.append((_residuals(up.tolist(), setup=setup, method=method,
                                   conventions=conventions)
                        - _residuals(down.tolist(), setup=setup, method=method,
                                     conventions=conventions)) / (2.0 * h))
    return np.column_stack(columns)


def fit_inertia(*, setup: HipparcosSetup, starts: Sequence[Sequence[float]] | None = None,
                method: Method = "numerical", conventions: Conventions = PAPER_CONVENTIONS,
                same_tolerance: float = 1e-3) -> InertiaFit:
    """Least-squares principal moments (Ix, Iy, Iz) reproducing the 30 printed entries.

    ``starts``: starting inertias (default :data:`DEFAULT_STARTS` and the set-up's own);
    the best end point is the fit; ``same_minimum`` says whether all ends agree to
    ``same_tolerance`` (relative). The 1-sigma is from the Jacobian at the minimum,
    ``sqrt(diag((J^T J)^-1)) * ROUNDING_RMS_ARCMIN``: the printed entries' rounding is the
    measurement error. ``method``: the propagator of every entry (``"perturbation"`` or
    ``"numerical"``).
    """
    points: list[tuple[float, ...]] = []
    for s in (starts if starts is not None else (setup.inertia, *DEFAULT_STARTS)):
        point = tuple(float(v) for v in s)
        if len(point) != 3:
            raise ValueError(f"a starting inertia is 3 principal moments, got {point!r}")
        if point not in points:
            points.append(point)
    if not points:
        raise ValueError("starts must hold at least one starting inertia")
    began = time.perf_counter()
    ends = [_fit_one(p, setup=setup, method=method, conventions=conventions) for p in points]
    best = min(ends, key=lambda e: e.residual_rms_arcmin)
    try:
        jac = _jacobian(best.inertia, setup=setup, method=method, conventions=conventions)
        variance = np.diag(np.linalg.inv(jac.T @ jac))
        if not np.all(np.isfinite(variance) & (variance > 0)):  # numerically singular
            raise np.linalg.LinAlgError("J^T J is not positive definite")
        sd = np.sqrt(variance) * ROUNDING_RMS_ARCMIN
    except (np.linalg.LinAlgError, InertiaError):
        # singular, or a minimum on the triangle-inequality wall (a wrong convention's
        # fit): no finite 1-sigma
        sd = np.full(3, math.inf)
    ref = np.array(best.inertia)
    same = all(float(np.max(np.abs(np.array(e.inertia) / ref - 1.0))) <= same_tolerance
               for e in ends)
    sdx, sdy, sdz = (float(v) for v in sd)
    return InertiaFit(inertia=best.inertia, stddev=(sdx, sdy, sdz),
                      residual_rms_arcmin=best.residual_rms_arcmin, method=method,
                      conventions=conventions, starts=tuple(ends),
                      same_minimum=same, seconds=time.perf_counter() - began)


@dataclass(frozen=True)
class Table2Optimum:
    """The minimax torque direction: the alpha (deg) minimising the largest |Delta| over
    the five initial-rate rows, searched over the table's range; that worst |Delta|."""

    alpha_deg: float
    worst_shift_arcmin: float
    row_shifts_arcmin: tuple[float, ...] = field(default=())


def table2_optimum(inertia: Sequence[float] | None = None, *,
                   scenario: Scenario | None = None, setup: HipparcosSetup | None = None,
                   method: Method = "numerical",
                   alpha_range_deg: tuple[float, float] = (ALPHAS_DEG[0], ALPHAS_DEG[-1]),
                   conventions: Conventions = PAPER_CONVENTIONS) -> Table2Optimum:
    """The paper's optimum torque direction for HIPPARCOS (about -8 deg, 22 arcmin).

    ``inertia``: default the set-up's (the scenario file carries the fitted inertia);
    ``scenario``/``setup``: default the packaged ``scenarios/hipparcos_init.yaml``.
    The largest |Delta| over the rows is minimised in alpha (deg) over ``alpha_range_deg``
    (the paper's -30 ... 20 deg; over the whole circle a second, equivalent optimum lies
    180 deg away, where the torque's shift is again zero).
    """
    if setup is None:
        if scenario is None:
            from attitude_predictor.core.scenario import load_scenario
            from attitude_predictor.resources import config_path
            scenario = load_scenario(config_path("scenarios/hipparcos_init.yaml"))
        setup = setup_from_scenario(scenario)
    body = list(setup.inertia if inertia is None else inertia)

    def rows(alpha: float) -> FloatArray:
        return shift_table(body, setup=setup, alphas_deg=(alpha,), method=method,
                           conventions=conventions)[:, 0]

    def worst(alpha: float) -> float:
        return float(np.max(np.abs(rows(alpha))))

    lo, hi = (float(v) for v in alpha_range_deg)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"alpha_range_deg must be (low, high) finite with low < high, "
                         f"got {alpha_range_deg!r}")
    # a 1-deg grid brackets the minimum of the (piecewise smooth) worst case, Brent refines
    grid = np.linspace(lo, hi, max(2, round(hi - lo) + 1))
    values = [worst(float(a)) for a in grid]
    k = int(np.argmin(values))
    bracket = (float(grid[max(k - 1, 0)]), float(grid[min(k + 1, len(grid) - 1)]))
    found = minimize_scalar(worst, bounds=bracket, method="bounded",
                            options={"xatol": 1e-4})
    alpha = float(found.x) if float(found.fun) <= values[k] else float(grid[k])
    shifts = rows(alpha)
    return Table2Optimum(alpha_deg=alpha, worst_shift_arcmin=float(np.max(np.abs(shifts))),
                         row_shifts_arcmin=tuple(float(v) for v in shifts))


@dataclass(frozen=True)
class Table2:
    """Everything ``paper --table 2`` prints."""

    fit: InertiaFit
    reproduced_arcmin: FloatArray  # rows RATE_ROWS_DEG_H x columns ALPHAS_DEG
    optimum: Table2Optimum


def table2(scenario: Scenario, *, method: Method = "numerical",
           starts: Sequence[Sequence[float]] | None = None) -> Table2:
    """Fit the inertia to Table 2, reproduce the table with it, find the optimum alpha."""
    setup = setup_from_scenario(scenario)
    fit = fit_inertia(setup=setup, starts=starts, method=method)
    reproduced = shift_table(fit.inertia, setup=setup, method=method)
    optimum = table2_optimum(fit.inertia, setup=setup, method=method)
    return Table2(fit=fit, reproduced_arcmin=reproduced, optimum=optimum)


def table2_json(result: Table2) -> dict[str, object]:
    """The ``paper --table 2 --json`` object."""
    entries = [{"initial_rates_deg_h": [row[0], row[1]], "alpha_deg": alpha,
                "printed_arcmin": PAPER_TABLE_2[i][j],
                "reproduced_arcmin": float(result.reproduced_arcmin[i, j])}
               for i, row in enumerate(RATE_ROWS_DEG_H) for j, alpha in enumerate(ALPHAS_DEG)]
    return {"fitted_inertia": list(result.fit.inertia),
            "fitted_inertia_stddev": list(result.fit.stddev),
            "residual_rms_arcmin": result.fit.residual_rms_arcmin,
            "optimum_alpha_deg": result.optimum.alpha_deg,
            "optimum_worst_shift_arcmin": result.optimum.worst_shift_arcmin,
            "method": result.fit.method,
            "same_minimum_from_every_start": result.fit.same_minimum,
            "starts": [{"start_inertia": list(s.start), "end_inertia": list(s.inertia),
                        "residual_rms_arcmin": s.residual_rms_arcmin} for s in result.fit.starts],
            "entries": entries}


def convention_residuals(*, setup: HipparcosSetup, method: Method = "numerical",
                         starts: Sequence[Sequence[float]] | None = None
                         ) -> list[tuple[Conventions, InertiaFit]]:
    """The best fit under each combination of the three conventions (3 x 2 x 2 = 12 fits)."""
    out = []
    for euler in ("hamilton", "conjugate", "scalar_last"):
        for scan in (1, -1):
            for sign in (1, -1):
                conv = Conventions(scan_sign=scan, alpha_sign=sign, euler=euler)
                out.append((conv, fit_inertia(setup=setup, starts=starts, method=method,
                                              conventions=conv)))
    return out


def format_table2(result: Table2) -> str:
    fit, opt = result.fit, result.optimum
    head = "".join(f"{a:>12.0f}" for a in ALPHAS_DEG)
    lines = [
        "HIPPARCOS field-of-view shift after one basic-angle scan (van der Ha 1985, "
        "Table 2), arcmin",
        "reproduced / printed, torque direction alpha (deg) from x in the equatorial plane",
        f"{'wx wy deg/h':<12}{head}",
    ]
    for i, (wx, wy) in enumerate(RATE_ROWS_DEG_H):
        cells = "".join(f"{result.reproduced_arcmin[i, j]:>7.2f} /{PAPER_TABLE_2[i][j]:>3.0f}"
                        for j in range(len(ALPHAS_DEG)))
        lines.append(f"{wx:>4.0f} {wy:>4.0f}   {cells}")
    ix, iy, iz = fit.inertia
    sx, sy, sz = fit.stddev
    lines += [
        f"fitted inertia Ix, Iy, Iz = {ix:.1f} +- {sx:.1f}, {iy:.1f} +- {sy:.1f}, "
        f"{iz:.1f} +- {sz:.1f} kg m^2 (1 sigma from the Jacobian, entries rounded to whole "
        f"arcmin: rms {ROUNDING_RMS_ARCMIN:.2f})",
        f"residual rms {fit.residual_rms_arcmin:.3f} arcmin; {len(fit.starts)} starting "
        f"points {'reach the same minimum' if fit.same_minimum else 'reach DIFFERENT minima'}"
        f" ({fit.method} method, fit {fit.seconds:.1f} s)",
        f"optimum (minimax over the rows) alpha = {opt.alpha_deg:.2f} deg, worst shift "
        f"{opt.worst_shift_arcmin:.2f} arcmin | paper: alpha ~ {PAPER_OPTIMUM_ALPHA_DEG:.0f} "
        f"deg, ~ {PAPER_OPTIMUM_WORST_SHIFT_ARCMIN:.0f} arcmin",
    ]
    for s in fit.starts:
        lines.append(f"  start ({s.start[0]:g}, {s.start[1]:g}, {s.start[2]:g}) -> "
                     f"({s.inertia[0]:.2f}, {s.inertia[1]:.2f}, {s.inertia[2]:.2f}), "
                     f"rms {s.residual_rms_arcmin:.3f} arcmin, {s.evaluations} evaluations")
    return "\n".join(lines)
