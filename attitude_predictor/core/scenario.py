"""The scenario file: one YAML schema for a rigid body, its initial state and torques.

Used by ``attitude-predictor paper``, the torque profile node, the simulator and
``attitude-predictor record``::

    name: geos1_manoeuvre               # optional, defaults to the file name
    description: free text              # optional
    inertia: [100, 150, 185.42]         # kg m^2: 3 principal moments or 9 tensor numbers
    initial_rates: [0.0, 0.0, 1.1488]   # rad/s, body frame
    initial_attitude: [0, 0, 0, 1]      # x y z w, optional (identity)
    duration: 82.0                      # s
    spin_axis: auto                     # optional: auto | x | y | z
    torque_schedule:                    # optional; torque holds until the next entry,
      - {t: 0.0, torque: [3.26, -3.89, 0.0]}   # zero before the first (s, N m body)
      - {t: 82.0, torque: [0, 0, 0]}
    variants:                           # optional: named overrides of the fields above
      manoeuvre_1: {duration: 82.0, initial_rates: [0, 0, 1.1488]}
    dispersions: {...}                  # optional: Monte Carlo dispersions and
    spin_rate_limit: {min: 1.0}         # limit, see attitude_predictor.dispersion.schema

The file is read by :func:`attitude_predictor.core.yamlio.load_yaml` (bounded size,
nesting and alias expansion). Every error is a :class:`ScenarioError` naming the file
and the field.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from attitude_predictor.core.rigid_body import InertiaError, RigidBody
from attitude_predictor.core.yamlio import YamlError, load_yaml, read_text

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario"]

_FIELDS = {"name", "description", "inertia", "initial_rates", "initial_attitude", "duration",
           "spin_axis", "torque_schedule", "variants", "dispersions", "spin_rate_limit"}


class ScenarioError(ValueError):
    """A scenario file that cannot be read or breaks the schema."""


@dataclass(frozen=True)
class Scenario:
    name: str
    inertia: tuple[float, ...]
    initial_rates: tuple[float, float, float]
    duration: float
    initial_attitude: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    torque_schedule: tuple[tuple[float, tuple[float, float, float]], ...] = ()
    spin_axis: str = "auto"
    description: str = ""
    variants: Mapping[str, Scenario] = field(default_factory=dict)
    # raw mappings, validated by attitude_predictor.dispersion.schema
    dispersions: Mapping[str, Any] | None = None
    spin_rate_limit: Mapping[str, Any] | None = None

    def torque_at(self, t: float) -> tuple[float, float, float]:
        """The commanded torque in effect at ``t`` s (zero before the first entry)."""
        current = (0.0, 0.0, 0.0)
        for start, torque in self.torque_schedule:
            if start <= t:
                current = torque
        return current


def _numbers(value: Any, where: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{where} must be a list of {' or '.join(map(str, sizes))} numbers, "
                            f"got {value!r}")
    try:
        out = tuple(float(v) for v in value if not isinstance(v, bool))
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where} must hold numbers only, got {value!r}") from exc
    if len(out) != len(value) or len(out) not in sizes:
        raise ScenarioError(f"{where} must be a list of {' or '.join(map(str, sizes))} numbers, "
                            f"got {value!r}")
    if not all(math.isfinite(v) for v in out):
        raise ScenarioError(f"{where} must be finite, got {value!r}")
    return out


def _build(data: Mapping[str, Any], where: str, base: Scenario | None) -> Scenario:
    unknown = set(data) - _FIELDS
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; "
                            f"known: {', '.join(sorted(_FIELDS))}")
    values: dict[str, Any] = {}
    if "inertia" in data:
        values["inertia"] = _numbers(data["inertia"], f"{where}: inertia", (3, 9))
        try:
            RigidBody.from_inertia(values["inertia"])
        except InertiaError as exc:
            raise ScenarioError(f"{where}: inertia: {exc}") from exc
    if "initial_rates" in data:
        values["initial_rates"] = _numbers(data["initial_rates"], f"{where}: initial_rates", (3,))
    if "initial_attitude" in data:
        q = _numbers(data["initial_attitude"], f"{where}: initial_attitude", (4,))
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-6:
            raise ScenarioError(f"{where}: initial_attitude must be a unit quaternion "
                                f"(x y z w), its norm is {norm:g}")
        values["initial_attitude"] = tuple(v / norm for v in q)
    if "duration" in data:
        (duration,) = _numbers([data["duration"]], f"{where}: duration", (1,))
        if duration <= 0:
            raise ScenarioError(f"{where}: duration must be > 0 s, got {duration}")
        values["duration"] = duration
    if "spin_axis" in data:
        if data["spin_axis"] not in ("auto", "x", "y", "z"):
            raise ScenarioError(f"{where}: spin_axis must be auto, x, y or z, "
                                f"got {data['spin_axis']!r}")
        values["spin_axis"] = data["spin_axis"]
    if "torque_schedule" in data:
        entries = data["torque_schedule"] or []
        if not isinstance(entries, list):
            raise ScenarioError(f"{where}: torque_schedule must be a list of {{t, torque}}")
        schedule = []
        for i, entry in enumerate(entries):
            here = f"{where}: torque_schedule[{i}]"
            if not isinstance(entry, Mapping) or set(entry) != {"t", "torque"}:
                raise ScenarioError(f"{here} must be a mapping with keys t and torque, "
                                    f"got {entry!r}")
            (t,) = _numbers([entry["t"]], f"{here}.t", (1,))
            schedule.append((t, _numbers(entry["torque"], f"{here}.torque", (3,))))
        if any(b[0] < a[0] for a, b in itertools.pairwise(schedule)):
            raise ScenarioError(f"{where}: torque_schedule must be sorted by t")
        values["torque_schedule"] = tuple(schedule)
    for key in ("dispersions", "spin_rate_limit"):
        if key in data:
            values[key] = data[key]
    for key in ("name", "description"):
        if key in data:
            values[key] = str(data[key])
    if base is not None:
        return replace(base, **values, variants={})
    missing = {"inertia", "initial_rates", "duration"} - set(values)
    if missing:
        raise ScenarioError(f"{where}: missing required field(s) {', '.join(sorted(missing))}")
    scenario = Scenario(**values)
    variants = data.get("variants") or {}
    if not isinstance(variants, Mapping):
        raise ScenarioError(f"{where}: variants must be a mapping of name to overrides")
    built = {}
    for name, override in variants.items():
        if not isinstance(override, Mapping) or "variants" in override:
            raise ScenarioError(f"{where}: variants.{name} must be a mapping of field overrides")
        built[str(name)] = _build({"name": str(name), **override}, f"{where}: variants.{name}",
                                  scenario)
    return replace(scenario, variants=built)


def parse_scenario(data: Any, *, source: str = "scenario", default_name: str = "scenario"
                   ) -> Scenario:
    """Build a :class:`Scenario` from already-parsed YAML data."""
    if not isinstance(data, Mapping):
        raise ScenarioError(
            f"{source}: a scenario must be a YAML mapping, got {type(data).__name__}")
    return _build({"name": default_name, **data}, source, None)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        # bounded size, nesting and alias expansion (core.yamlio)
        data = load_yaml(read_text(p, what="scenario file"), source=str(p))
    except YamlError as exc:
        raise ScenarioError(str(exc)) from None
    return parse_scenario(data, source=str(p), default_name=p.stem)
