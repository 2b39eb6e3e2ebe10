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


def test_torque_free_scenario_has_no_relative_difference(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """No torque, no nutation: both spin changes are zero (the numerical one to its
    rtol, ~1e-15 of the spin), so a relative difference (a naive ratio gives -100 %) has
    no meaning: n/a."""
    from attitude_predictor.cli import main

    path = tmp_path / "free.yaml"
    path.write_text("inertia: [100.0, 150.0, 185.42]\ninitial_rates: [0.0, 0.0, 1.15]\n"
                    "duration: 50.0\nspin_axis: z\n"
                    "torque_schedule:\n  - {t: 0.0, torque: [0.0, 0.0, 0.0]}\n")
    [row] = spin_change_table(load_scenario(path))
    assert row.relative_difference is None
    assert main(["paper", "--table", "1", "--scenario", str(path)]) == 0
    out = capsys.readouterr().out
    assert "n/a" in out and "-100.00" not in out
