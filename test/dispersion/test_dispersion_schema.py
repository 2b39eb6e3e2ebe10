"""The ``dispersions`` schema: one clear error per mistake; draws that depend only on
the seed and the sample index; rejection of invalid bodies."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from attitude_predictor.cli import main
from attitude_predictor.core.scenario import load_scenario, parse_scenario
from attitude_predictor.dispersion.schema import (
    DispersionError,
    draw_samples,
    parse_dispersions,
    parse_spin_rate_limit,
)
from attitude_predictor.resources import config_path

BASE: dict[str, Any] = {
    "inertia": [100.0, 150.0, 185.42], "initial_rates": [0.0, 0.0, 1.15], "duration": 100.0,
    "spin_axis": "z",
    "torque_schedule": [{"t": 0.0, "torque": [3.26, -3.89, 0.0]},
                        {"t": 50.0, "torque": [0.0, 0.0, 0.0]}],
}


def _scenario(dispersions: Any = None, **extra: Any) -> Any:
    return parse_scenario({**BASE, **extra, "dispersions": dispersions})


@pytest.mark.parametrize("dispersions, words", [
    ({"inertia": {"relative": -0.1}}, "sigma must be >= 0"),
    ({"inertia": {"relative": {"distribution": "normal", "sigma": -1}}}, "sigma must be >= 0"),
    ({"initial_rates": {"distribution": "uniform", "low": 1.0, "high": 0.5}},
     r"low \(1.0\) must be <= high"),
    ({"torque": {"direction": {"distribution": "truncated_normal", "sigma": 0.1, "low": 0.1,
                               "high": 0.2}}}, "low <= 0 <= high"),
    ({"inertia": {"relativ": 0.1}}, "unknown key"),
    ({"spin": 0.1}, "unknown key"),
    ({"initial_rates": {"distribution": "gauss", "sigma": 1}}, "distribution must be one of"),
    ({"initial_rates": {"distribution": "uniform", "sigma": 1}}, "takes exactly high, low"),
    ({"initial_rates": [0.1, 0.1]}, "list of 3"),
    ({"torque_schedule": [{"t": 1.0}]}, "list of 2 entries"),
    ({"torque_schedule": [{}, {"size": 1.0}]}, "unknown key"),
    ({"initial_attitude": "big"}, "must be a number"),
])
def test_bad_dispersions_are_one_clear_error(dispersions: Any, words: str) -> None:
    scenario = _scenario(dispersions)
    with pytest.raises(DispersionError, match=words):
        parse_dispersions(scenario.dispersions, scenario)


@pytest.mark.parametrize("limit, words", [
    ({}, "needs min and/or max"), ({"min": 2.0, "max": 1.0}, "must be < max"),
    ({"low": 1.0}, "unknown key"), ({"min": "x"}, "must be a number"),
])
def test_bad_spin_rate_limit(limit: Any, words: str) -> None:
    with pytest.raises(DispersionError, match=words):
        parse_spin_rate_limit(limit)


def test_cli_reports_a_bad_dispersion_in_one_line(tmp_path: Any, capsys: Any) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("inertia: [100, 150, 185]\ninitial_rates: [0, 0, 1]\nduration: 10\n"
                    "dispersions: {inertia: {relative: -0.02}}\n")
    assert main(["dispersion", str(path), "--samples", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dispersions.inertia.relative" in err[0]


DISPERSED = {
    "inertia": {"relative": 0.02, "absolute": [{"distribution": "uniform", "low": -1,
                                                "high": 1}, 0.5, 0.5]},
    "initial_rates": 1e-3, "initial_attitude": 0.01,
    "torque": {"magnitude": 0.03, "direction": {"distribution": "truncated_normal",
                                                "sigma": 0.02, "low": -0.03, "high": 0.03}},
    "torque_schedule": [{}, {"t": {"distribution": "uniform", "low": -2.0, "high": 2.0}}],
}


def test_a_sample_depends_only_on_seed_and_index() -> None:
    scenario = _scenario(DISPERSED)
    d = parse_dispersions(scenario.dispersions, scenario)
    whole = draw_samples(seed=7, start=0, stop=700, scenario=scenario, dispersions=d)
    pieces = [draw_samples(seed=7, start=a, stop=b, scenario=scenario, dispersions=d)
              for a, b in ((0, 100), (100, 555), (555, 700))]
    for name in ("inertia", "moments", "omega0", "q0", "schedule_t", "schedule_torque"):
        joined = np.concatenate([getattr(p, name) for p in pieces])
        assert np.array_equal(joined, getattr(whole, name)), name
    assert whole.rejected == sum(p.rejected for p in pieces)
    other = draw_samples(seed=8, start=0, stop=700, scenario=scenario, dispersions=d)
    assert not np.array_equal(other.omega0, whole.omega0)


def test_draws_follow_their_distributions() -> None:
    scenario = _scenario(DISPERSED)
    d = parse_dispersions(scenario.dispersions, scenario)
    s = draw_samples(seed=1, start=0, stop=4000, scenario=scenario, dispersions=d)
    shift = s.schedule_t[:, 1] - 50.0
    assert np.all(np.abs(shift) <= 2.0) and abs(np.std(shift) - 4 / np.sqrt(12)) < 0.05
    assert np.all(s.schedule_t[:, 0] == 0.0)
    angle = np.arccos(np.clip(s.schedule_torque[:, 0] @ [3.26, -3.89, 0.0]
                              / np.linalg.norm(s.schedule_torque[:, 0], axis=1)
                              / np.hypot(3.26, 3.89), -1, 1))
    assert np.max(angle) <= 0.03 * np.sqrt(2) + 1e-12  # two truncated components
    assert np.all(s.schedule_torque[:, 1] == 0.0)  # a zero torque stays zero
    assert np.all(np.abs(np.linalg.norm(s.q0, axis=1) - 1) < 1e-12)


def test_invalid_bodies_are_rejected_and_counted() -> None:
    # 30 % per moment: many draws break the major-axis spin or the triangle inequality
    scenario = _scenario({"inertia": {"relative": 0.3}})
    d = parse_dispersions(scenario.dispersions, scenario)
    s = draw_samples(seed=3, start=0, stop=1000, scenario=scenario, dispersions=d)
    m = s.moments
    assert s.rejected > 100
    assert np.all(m[:, 2] > np.maximum(m[:, 0], m[:, 1]))  # still the major axis
    total = m.sum(axis=1)
    assert np.all(m <= total[:, None] - m) and np.all(m > 0)


def test_example_scenarios_parse() -> None:
    for name in ("geos1_dispersion", "hipparcos_dispersion"):
        scenario = load_scenario(config_path(f"scenarios/{name}.yaml"))
        assert not parse_dispersions(scenario.dispersions, scenario).empty
        assert parse_spin_rate_limit(scenario.spin_rate_limit) is not None
