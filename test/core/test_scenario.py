"""The scenario YAML schema."""

from __future__ import annotations

from pathlib import Path

import pytest

from attitude_predictor.core.scenario import ScenarioError, load_scenario, parse_scenario

CONFIG = Path(__file__).resolve().parents[2] / "config" / "scenarios"
BASE = {"inertia": [100, 120, 150], "initial_rates": [0, 0, 1], "duration": 10}


@pytest.mark.parametrize("name", ["geos1_manoeuvre", "hipparcos_init"])
def test_shipped_scenarios_load(name: str) -> None:
    s = load_scenario(CONFIG / f"{name}.yaml")
    assert s.name == name and s.duration > 0 and len(s.inertia) == 3


def test_geos_variants_and_torque_lookup() -> None:
    s = load_scenario(CONFIG / "geos1_manoeuvre.yaml")
    assert set(s.variants) == {"manoeuvre_1", "manoeuvre_2"}
    m1 = s.variants["manoeuvre_1"]
    assert m1.duration == 82.0 and m1.inertia == s.inertia
    assert s.torque_at(-1.0) == (0.0, 0.0, 0.0)
    assert s.torque_at(10.0)[0] == pytest.approx(3.2621, abs=1e-4)
    assert s.torque_at(190.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("change", "match"), [
    ({"inertia": [100, 120]}, "inertia"),
    ({"inertia": [100, 120, 300]}, "triangle"),
    ({"initial_rates": [0, "a", 1]}, "initial_rates"),
    ({"initial_attitude": [0, 0, 0, 2]}, "unit quaternion"),
    ({"duration": -1}, "duration"),
    ({"spin_axis": "w"}, "spin_axis"),
    ({"torque_schedule": [{"t": 0, "torque": [1, 2]}]}, r"torque_schedule\[0\]\.torque"),
    ({"torque_schedule": [{"t": 2, "torque": [0, 0, 0]}, {"t": 1, "torque": [0, 0, 0]}]},
     "sorted"),
    ({"torque_schedule": [{"time": 0, "torque": [0, 0, 0]}]}, "keys t and torque"),
    ({"colour": "red"}, "unknown field"),
    ({"variants": {"a": {"duration": 0}}}, "variants.a: duration"),
])
def test_schema_errors_name_the_field(change: dict[str, object], match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_scenario({**BASE, **change})


def test_missing_fields_and_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="missing required"):
        parse_scenario({"inertia": [100, 120, 150]})
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("inertia: [1, 2\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
