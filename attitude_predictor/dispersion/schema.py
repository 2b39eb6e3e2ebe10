"""The scenario's ``dispersions`` and ``spin_rate_limit`` keys: parsing and drawing.

Schema (every key optional; a *distribution* is the deviation from the nominal value)::

    dispersions:
      inertia:                       # principal moments (as given, or ascending)
        relative: {distribution: normal, sigma: 0.02}   # I_k (1 + e_k), e_k independent
        absolute: [{distribution: uniform, low: -2, high: 2}, 0.5, 0.5]   # kg m^2, added
      initial_rates: {distribution: normal, sigma: 1.0e-3}        # rad/s, body frame
      initial_attitude: {distribution: normal, sigma: 0.01}       # rad, dtheta (body)
      torque:                        # every schedule entry, independently
        magnitude: {distribution: normal, sigma: 0.03}            # e of (1 + e)
        direction: {distribution: truncated_normal, sigma: 0.0175, low: -0.05, high: 0.05}
      torque_schedule:               # per entry (same order as the scenario's); overrides
        - {t: {distribution: uniform, low: -1.0, high: 1.0}}      # start time shift, s
        - {t: 0.5, magnitude: 0.01}
    spin_rate_limit: {min: 1.05, max: 1.3}                        # rad/s

A distribution is ``{distribution: normal, sigma: s}``, ``{distribution: uniform, low: a,
high: b}``, ``{distribution: truncated_normal, sigma: s, low: a, high: b}`` (normal
truncated to [a, b]), or a bare number ``s`` (normal, 1-sigma ``s``). Where a quantity
has three components (moments, rates, attitude) it is one distribution for each
component independently or a list of three. ``direction`` is the 1-sigma of each of
the two rotation components perpendicular to the torque (see
:mod:`attitude_predictor.core.uncertainty`). A draw whose moments break the triangle
inequality (or are not positive), whose spin axis changes type (major, minor) or
whose schedule start times go out of order is rejected and redrawn; rejections are
counted.

Sample ``i``'s draw depends only on the seed and ``i``: samples are drawn in blocks of
:data:`BLOCK` from a generator seeded by ``SeedSequence(seed, spawn_key=(block,))``,
a whole block at a time whatever the chunk, and rejected rows are redrawn from the same
block generator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.scenario import Scenario

__all__ = [
    "BLOCK",
    "DispersionError",
    "Dispersions",
    "Distribution",
    "DrawnInputs",
    "EntryDispersion",
    "SpinRateLimit",
    "draw_samples",
    "parse_dispersions",
    "parse_spin_rate_limit",
    "spin_reference",
]

FloatArray = NDArray[np.float64]
BLOCK = 256
_MAX_REDRAWS = 1000
_KINDS = {"normal": {"sigma"}, "uniform": {"low", "high"},
          "truncated_normal": {"sigma", "low", "high"}}


class DispersionError(ValueError):
    """A ``dispersions`` or ``spin_rate_limit`` entry that breaks the schema."""


@dataclass(frozen=True)
class Distribution:
    """A zero-centred deviation: normal (sigma), uniform [low, high], truncated normal."""

    kind: str
    sigma: float = 0.0
    low: float = -math.inf
    high: float = math.inf

    def sample(self, rng: np.random.Generator, shape: tuple[int, ...]) -> FloatArray:
        if self.kind == "uniform":
            return np.asarray(rng.uniform(self.low, self.high, shape), dtype=np.float64)
        if self.kind == "normal":
            return np.asarray(rng.standard_normal(shape) * self.sigma, dtype=np.float64)
        u = rng.uniform(0.0, 1.0, shape)
        if self.sigma == 0.0:
            return np.zeros(shape)
        lo, hi = ndtr(self.low / self.sigma), ndtr(self.high / self.sigma)
        x = ndtri(lo + u * (hi - lo)) * self.sigma
        return np.asarray(np.clip(x, self.low, self.high), dtype=np.float64)


@dataclass(frozen=True)
class SpinRateLimit:
    minimum: float | None = None
    maximum: float | None = None


@dataclass(frozen=True)
class EntryDispersion:
    magnitude: Distribution | None = None
    direction: Distribution | None = None
    t: Distribution | None = None


@dataclass(frozen=True)
class Dispersions:
    inertia_relative: tuple[Distribution, ...] | None = None
    inertia_absolute: tuple[Distribution, ...] | None = None
    initial_rates: tuple[Distribution, ...] | None = None
    initial_attitude: tuple[Distribution, ...] | None = None
    entries: tuple[EntryDispersion, ...] = field(default_factory=tuple)

    @property
    def empty(self) -> bool:
        return (self.inertia_relative is None and self.inertia_absolute is None
                and self.initial_rates is None and self.initial_attitude is None
                and all(e == EntryDispersion() for e in self.entries))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DispersionError(f"{where} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise DispersionError(f"{where} must be finite, got {value!r}")
    return number


def _distribution(value: Any, where: str) -> Distribution:
    if not isinstance(value, Mapping):
        sigma = _number(value, f"{where} (a bare number is a normal 1-sigma)")
        if sigma < 0:
            raise DispersionError(f"{where}: sigma must be >= 0, got {sigma}")
        return Distribution("normal", sigma=sigma)
    kind = value.get("distribution")
    if kind not in _KINDS:
        raise DispersionError(f"{where}.distribution must be one of {', '.join(_KINDS)}, "
                              f"got {kind!r}")
    keys = set(value) - {"distribution"}
    if keys != _KINDS[kind]:
        raise DispersionError(f"{where}: a {kind} distribution takes exactly "
                              f"{', '.join(sorted(_KINDS[kind]))}; got {', '.join(sorted(keys))}")
    numbers = {k: _number(value[k], f"{where}.{k}") for k in keys}
    if numbers.get("sigma", 0.0) < 0:
        raise DispersionError(f"{where}.sigma must be >= 0, got {numbers['sigma']}")
    if "low" in numbers:
        low, high = numbers["low"], numbers["high"]
        if not low <= high:
            raise DispersionError(f"{where}: low ({low}) must be <= high ({high})")
        if kind == "truncated_normal" and not low <= 0.0 <= high:
            raise DispersionError(f"{where}: a truncated normal deviation needs low <= 0 <= "
                                  f"high, got [{low}, {high}]")
    return Distribution(str(kind), **numbers)


def _three(value: Any, where: str) -> tuple[Distribution, ...]:
    if isinstance(value, list):
        if len(value) != 3:
            raise DispersionError(f"{where} must be one distribution or a list of 3, "
                                  f"got {len(value)} entries")
        return tuple(_distribution(v, f"{where}[{i}]") for i, v in enumerate(value))
    one = _distribution(value, where)
    return (one, one, one)


def _mapping(value: Any, where: str, known: set[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise DispersionError(f"{where} must be a mapping, got {value!r}")
    unknown = set(value) - known
    if unknown:
        raise DispersionError(f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))};"
                              f" known: {', '.join(sorted(known))}")
    return value


def _entry(value: Any, where: str, keys: set[str]) -> EntryDispersion:
    data = _mapping(value, where, keys)
    return EntryDispersion(**{k: _distribution(v, f"{where}.{k}") for k, v in data.items()})


def parse_dispersions(data: Any, scenario: Scenario, *, where: str = "dispersions"
                      ) -> Dispersions:
    """Validate a ``dispersions`` mapping against its scenario (one clear error)."""
    if data is None:
        return Dispersions(entries=tuple(EntryDispersion() for _ in scenario.torque_schedule))
    top = _mapping(data, where, {"inertia", "initial_rates", "initial_attitude", "torque",
                                 "torque_schedule"})
    out: dict[str, Any] = {}
    if "inertia" in top:
        inertia = _mapping(top["inertia"], f"{where}.inertia", {"relative", "absolute"})
        if not inertia:
            raise DispersionError(f"{where}.inertia needs relative and/or absolute")
        for key in ("relative", "absolute"):
            if key in inertia:
                out[f"inertia_{key}"] = _three(inertia[key], f"{where}.inertia.{key}")
    for key in ("initial_rates", "initial_attitude"):
        if key in top:
            out[key] = _three(top[key], f"{where}.{key}")
    common = (_entry(top["torque"], f"{where}.torque", {"magnitude", "direction"})
              if "torque" in top else EntryDispersion())
    per_entry = top.get("torque_schedule", [])
    count = len(scenario.torque_schedule)
    if not isinstance(per_entry, list) or len(per_entry) not in (0, count):
        raise DispersionError(f"{where}.torque_schedule must be a list of {count} entries "
                              f"(one per scenario torque_schedule entry), got {per_entry!r}")
    entries = []
    for i in range(count):
        own = (_entry(per_entry[i], f"{where}.torque_schedule[{i}]",
                      {"magnitude", "direction", "t"}) if per_entry else EntryDispersion())
        entries.append(EntryDispersion(magnitude=own.magnitude or common.magnitude,
                                       direction=own.direction or common.direction, t=own.t))
    return Dispersions(entries=tuple(entries), **out)


def parse_spin_rate_limit(data: Any, *, where: str = "spin_rate_limit") -> SpinRateLimit | None:
    if data is None:
        return None
    limit = _mapping(data, where, {"min", "max"})
    if not limit:
        raise DispersionError(f"{where} needs min and/or max (rad/s)")
    low = _number(limit["min"], f"{where}.min") if "min" in limit else None
    high = _number(limit["max"], f"{where}.max") if "max" in limit else None
    if low is not None and high is not None and not low < high:
        raise DispersionError(f"{where}: min ({low}) must be < max ({high})")
    return SpinRateLimit(low, high)


@dataclass(frozen=True)
class DrawnInputs:
    """One chunk's inputs. ``inertia`` ``(n, 3)`` moments or ``(n, 3, 3)`` tensors;
    ``schedule_t`` ``(n, P)`` start times and ``schedule_torque`` ``(n, P, 3)``."""

    index: NDArray[np.int64]
    inertia: FloatArray
    moments: FloatArray
    omega0: FloatArray
    q0: FloatArray
    schedule_t: FloatArray
    schedule_torque: FloatArray
    rejected: int


def _sample_three(rng: np.random.Generator, dists: tuple[Distribution, ...] | None,
                  n: int) -> FloatArray | None:
    if dists is None:
        return None
    return np.column_stack([d.sample(rng, (n,)) for d in dists])


def _draw_rows(rng: np.random.Generator, scenario: Scenario, dispersions: Dispersions,
               n: int) -> list[FloatArray]:
    """n raw draws (no rejection) in a fixed order of the generator's stream: principal
    moments (in :func:`~attitude_predictor.core.uncertainty.principal_decomposition`'s
    order), rates, attitudes, start times, torques."""
    nominal, _ = unc.principal_decomposition(scenario.inertia)
    moments = unc.apply_inertia(
        nominal, relative=_sample_three(rng, dispersions.inertia_relative, n),
        absolute=_sample_three(rng, dispersions.inertia_absolute, n))
    moments = np.broadcast_to(moments, (n, 3)).copy()
    rates = _sample_three(rng, dispersions.initial_rates, n)
    omega0 = np.tile(np.asarray(scenario.initial_rates, dtype=np.float64), (n, 1))
    if rates is not None:
        omega0 += rates
    dtheta = _sample_three(rng, dispersions.initial_attitude, n)
    q_nominal = np.asarray(scenario.initial_attitude, dtype=np.float64)
    q0 = (np.tile(q_nominal, (n, 1)) if dtheta is None
          else unc.apply_attitude(q_nominal, dtheta))
    entries = scenario.torque_schedule
    schedule_t = np.tile(np.array([t for t, _ in entries], dtype=np.float64), (n, 1))
    schedule_t = schedule_t.reshape(n, len(entries))
    torque = np.zeros((n, len(entries), 3))
    for k, ((_, nominal_torque), spec) in enumerate(
            zip(entries, dispersions.entries, strict=True)):
        magnitude = None if spec.magnitude is None else spec.magnitude.sample(rng, (n,))
        direction = None if spec.direction is None else spec.direction.sample(rng, (n, 2))
        torque[:, k] = unc.apply_torque(nominal_torque, magnitude=magnitude,
                                        direction=direction)
        if spec.t is not None:
            schedule_t[:, k] += spec.t.sample(rng, (n,))
    return [moments, omega0, q0, schedule_t, torque]


def spin_reference(scenario: Scenario) -> tuple[int, str]:
    """The nominal spin axis as an index into the principal moments (in
    ``principal_decomposition``'s order) and its kind (major, minor, ...)."""
    body = RigidBody.from_inertia(scenario.inertia)
    frame = body.frame_for(scenario.initial_rates, None if scenario.spin_axis == "auto"
                           else scenario.spin_axis)
    _, axes = unc.principal_decomposition(scenario.inertia)
    if axes is None:  # moments as given: the body axis closest to the spin axis
        return int(np.argmax(np.abs(body.axes[:, frame.spin_index]))), frame.spin_kind
    return frame.spin_index, frame.spin_kind


def _acceptable(moments: FloatArray, schedule_t: FloatArray,
                reference: tuple[int, str]) -> NDArray[np.bool_]:
    """Rows with positive moments obeying the triangle inequality, the nominal spin-axis
    kind, and ordered start times."""
    index, kind = reference
    total = moments.sum(axis=1)
    ok = np.all(moments > 0, axis=1) & np.all(moments <= (total[:, None] - moments), axis=1)
    spin = moments[:, index]
    others = np.delete(moments, index, axis=1)
    if kind == "major":
        ok &= np.all(spin[:, None] > others, axis=1)
    elif kind == "minor":
        ok &= np.all(spin[:, None] < others, axis=1)
    if schedule_t.shape[1] > 1:
        ok &= np.all(np.diff(schedule_t, axis=1) >= 0, axis=1)
    return np.asarray(ok, dtype=np.bool_)


def _block(seed: int, block: int, scenario: Scenario, dispersions: Dispersions,
           reference: tuple[int, str]) -> tuple[list[FloatArray], NDArray[np.int64]]:
    """One block of draws after rejection, and how often each row was redrawn."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(block,)))
    rows = _draw_rows(rng, scenario, dispersions, BLOCK)
    counts = np.zeros(BLOCK, dtype=np.int64)
    for _ in range(_MAX_REDRAWS):
        bad = ~_acceptable(rows[0], rows[3], reference)
        if not bad.any():
            return rows, counts
        counts[bad] += 1
        fresh = _draw_rows(rng, scenario, dispersions, int(bad.sum()))
        for arr, new in zip(rows, fresh, strict=True):
            arr[bad] = new
    raise DispersionError(f"dispersions: more than {_MAX_REDRAWS} redraws in block {block}: "
                          "the distributions leave almost no valid body (triangle inequality,"
                          " spin-axis type, schedule order)")


def draw_samples(*, seed: int, start: int, stop: int, scenario: Scenario,
                 dispersions: Dispersions) -> DrawnInputs:
    """Samples ``start .. stop-1``; each depends only on ``seed`` and its index.
    ``rejected`` counts the redraws of the samples in this range."""
    if not 0 <= start < stop:
        raise ValueError(f"sample range must satisfy 0 <= start < stop, got {start}..{stop}")
    reference = spin_reference(scenario)
    parts: list[list[FloatArray]] = []
    rejected = 0
    for block in range(start // BLOCK, (stop - 1) // BLOCK + 1):
        rows, counts = _block(seed, block, scenario, dispersions, reference)
        lo, hi = max(start - block * BLOCK, 0), min(stop - block * BLOCK, BLOCK)
        parts.append([arr[lo:hi] for arr in rows])
        rejected += int(counts[lo:hi].sum())
    moments, omega0, q0, schedule_t, torque = (np.concatenate([p[k] for p in parts])
                                               for k in range(5))
    _, axes = unc.principal_decomposition(scenario.inertia)
    inertia = moments if axes is None else np.einsum("ij,nj,kj->nik", axes, moments, axes)
    return DrawnInputs(np.arange(start, stop, dtype=np.int64), inertia, moments, omega0, q0,
                       schedule_t, torque, rejected)
