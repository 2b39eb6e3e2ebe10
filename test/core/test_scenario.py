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


def _bomb(levels: int = 9, width: int = 9) -> str:
    lines = [f"l0: &l0 [{', '.join(['1.0'] * width)}]"]
    lines += [f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("text", "match"), [
    # 9 levels of 9 anchors: 3.9e8 nodes once expanded (minutes, gigabytes unbounded)
    (_bomb() + "inertia: *l8\ninitial_rates: [0, 0, 1]\nduration: 1\n", "expands to more"),
    # a 20,000-deep list: a RecursionError traceback unbounded
    ("inertia: " + "[" * 20_000 + "]" * 20_000 + "\n", "deeper than"),
])
def test_hostile_yaml_is_a_scenario_error(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path)


def test_hipparcos_scenario_carries_the_fitted_inertia() -> None:
    """The inertia fitted to the paper's Table 2 (evaluation/paper_table2.py)."""
    s = load_scenario(CONFIG / "hipparcos_init.yaml")
    assert s.inertia == pytest.approx((383.2, 403.5, 343.04), abs=0.05)
