"""The paper's Table 1 (GEOS-1): eq. (45) column and the two propagators."""

from __future__ import annotations

from pathlib import Path

import pytest

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.evaluation.paper import format_table, spin_change_table

GEOS = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "geos1_manoeuvre.yaml"


@pytest.fixture(scope="module")
def rows():  # type: ignore[no-untyped-def]
    return {r.name: r for r in spin_change_table(load_scenario(GEOS))}


def test_eq45_column(rows) -> None:  # type: ignore[no-untyped-def]
    assert round(rows["manoeuvre_1"].eq45_rpm, 2) == -0.67
    assert round(rows["manoeuvre_2"].eq45_rpm, 2) == -1.47
    assert rows["manoeuvre_1"].inertia_parameter_j == pytest.approx(8.914e-5, rel=1e-3)


def test_perturbation_within_five_percent_of_numerical(rows) -> None:  # type: ignore[no-untyped-def]
    """Measured: -0.656 vs -0.670 rpm (2.0 %) and -1.625 vs -1.669 rpm (2.6 %)."""
    for row in rows.values():
        assert row.method_used == "perturbation"
        assert abs(row.relative_difference) <= 0.05
        assert row.numerical_rpm < 0  # a spin-down


def test_table_text(rows) -> None:  # type: ignore[no-untyped-def]
    text = format_table(list(rows.values()))
    assert "-0.67" in text and "-1.47" in text
