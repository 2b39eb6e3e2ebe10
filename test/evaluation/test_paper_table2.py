"""The paper's Table 2 (HIPPARCOS): the inertia fitted to the printed entries, the
reproduced table, the minimax torque direction and ``paper --table 2 --json``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.evaluation import paper_table2 as t2

HIPPARCOS = (Path(__file__).resolve().parents[2] / "config" / "scenarios"
             / "hipparcos_init.yaml")
PRINTED = np.array(t2.PAPER_TABLE_2)
N_ENTRIES, N_PARAMETERS = PRINTED.size, 3
# The rms of 30 residuals of a 3-parameter least-squares fit to entries rounded to whole
# arcmin is ROUNDING_RMS * sqrt(27/30) = 0.27 arcmin; its own 1-sigma spread (uniform
# rounding: var(e^2) = 1/80 - 1/144 arcmin^4 over 30 entries) is 0.024 arcmin. Allowed:
# the rounding rms itself plus three of those spreads.
RMS_SPREAD = math.sqrt((1 / 80 - 1 / 144) / N_ENTRIES) / (2 * t2.ROUNDING_RMS_ARCMIN)
RMS_BOUND = t2.ROUNDING_RMS_ARCMIN + 3 * RMS_SPREAD


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario(HIPPARCOS)


@pytest.fixture(scope="module")
def setup(scenario):  # type: ignore[no-untyped-def]
    return t2.setup_from_scenario(scenario)


@pytest.fixture(scope="module")
def result(scenario):  # type: ignore[no-untyped-def]
    """The whole ``paper --table 2`` pipeline, the fit started from the scenario's inertia
    only (the multi-start fit is the slow test below)."""
    return t2.table2(scenario, starts=[scenario.inertia])


def test_setup_is_the_papers(setup) -> None:  # type: ignore[no-untyped-def]
    """Sec. 4.2: 168.75 deg/h scan, 11 micro-N m torque, t1 = 20.6 min."""
    assert setup.scan_rate == pytest.approx(168.75 * t2.DEG_H, rel=1e-12)
    assert setup.torque_magnitude == pytest.approx(11e-6, rel=1e-12)
    assert setup.t1 == pytest.approx(20.6 * 60.0)


def test_fov_shift_is_eq46() -> None:
    """A rotation by theta about -y lifts the following field of view (c, -s, 0) to
    inertial z by c sin(theta); eq. (46) gives 2 c (beta delta - alpha gamma) = c sin(theta)."""
    theta = 0.01
    q = (0.0, -math.sin(theta / 2), 0.0, math.cos(theta / 2))
    c = math.cos(math.radians(t2.HALF_BASIC_ANGLE_DEG))
    assert t2.fov_shift(q) == pytest.approx(c * math.sin(theta), rel=1e-12)


def test_fit_reproduces_the_printed_table(result, scenario) -> None:  # type: ignore[no-untyped-def]
    """Residual rms within the rounding (measured 0.242 arcmin), and the scenario file
    carries this least-squares minimum (to the 0.1 kg m^2 it is written with)."""
    fit = result.fit
    residual = result.reproduced_arcmin - PRINTED
    rms = float(np.sqrt(np.mean(residual**2)))
    assert rms == pytest.approx(fit.residual_rms_arcmin, abs=1e-9)
    assert rms < RMS_BOUND
    for fitted, stored, sigma in zip(fit.inertia, scenario.inertia, fit.stddev, strict=True):
        assert abs(fitted - stored) < max(0.1, 0.05 * sigma)


def test_stddev_from_the_jacobian(result) -> None:  # type: ignore[no-untyped-def]
    """1-sigma of a few kg m^2 (measured 3.4, 1.2, 4.3): finite, positive, well below the
    moments, and what the scenario file's comment says."""
    sd = np.array(result.fit.stddev)
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)
    assert np.all(sd < 0.05 * np.array(result.fit.inertia))
    assert sd == pytest.approx([3.4, 1.2, 4.3], abs=0.1)


def test_minimax_optimum_near_the_papers(result) -> None:  # type: ignore[no-untyped-def]
    """The paper: about -8 deg, worst shift about 22 arcmin (measured -8.19 deg, 21.94)."""
    opt = result.optimum
    assert abs(opt.alpha_deg - t2.PAPER_OPTIMUM_ALPHA_DEG) <= 1.0
    assert abs(opt.worst_shift_arcmin - t2.PAPER_OPTIMUM_WORST_SHIFT_ARCMIN) <= 1.5
    # minimax: the worst row is no better a step either side
    assert opt.worst_shift_arcmin == pytest.approx(max(abs(v) for v in opt.row_shifts_arcmin))


def test_table2_optimum_default_uses_the_scenario(result) -> None:  # type: ignore[no-untyped-def]
    """The planning track's entry point: default inertia = the packaged scenario's."""
    opt = t2.table2_optimum()
    assert opt.alpha_deg == pytest.approx(result.optimum.alpha_deg, abs=0.05)
    assert opt.worst_shift_arcmin == pytest.approx(result.optimum.worst_shift_arcmin,
                                                   abs=0.05)


def test_perturbation_and_numerical_agree(setup, result) -> None:  # type: ignore[no-untyped-def]
    """Same table within 0.05 arcmin (measured 0.003 arcmin: eps ~ 1e-2 here)."""
    pert = t2.shift_table(result.fit.inertia, setup=setup, method="perturbation")
    assert float(np.max(np.abs(pert - result.reproduced_arcmin))) < 0.05


def test_a_wrong_convention_does_not_fit(setup, result) -> None:  # type: ignore[no-untyped-def]
    """At the fitted inertia each single wrong convention misses the table by far more
    than the rounding (the README lists each one's own best fit)."""
    for wrong in (t2.Conventions(scan_sign=-1), t2.Conventions(alpha_sign=-1),
                  t2.Conventions(euler="conjugate")):
        table = t2.shift_table(result.fit.inertia, setup=setup, conventions=wrong)
        assert float(np.sqrt(np.mean((table - PRINTED) ** 2))) > 10 * RMS_BOUND


def test_json_object(result, monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
                     capsys: pytest.CaptureFixture[str]) -> None:
    """``paper --table 2 --json``: one object with the issue's keys and 30 entries."""
    from attitude_predictor.cli import main

    monkeypatch.setattr(t2, "table2", lambda *_a, **_k: result)
    assert main(["paper", "--table", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("fitted_inertia", "fitted_inertia_stddev", "residual_rms_arcmin",
                "optimum_alpha_deg", "optimum_worst_shift_arcmin", "entries"):
        assert key in data
    assert data["fitted_inertia"] == pytest.approx(list(result.fit.inertia))
    entries = data["entries"]
    assert len(entries) == N_ENTRIES
    first = entries[0]
    assert set(first) == {"initial_rates_deg_h", "alpha_deg", "printed_arcmin",
                          "reproduced_arcmin"}
    assert first["initial_rates_deg_h"] == [0.0, 0.0] and first["alpha_deg"] == -30.0
    assert first["printed_arcmin"] == 26.0
    assert first["reproduced_arcmin"] == pytest.approx(result.reproduced_arcmin[0, 0])


def test_text_output(result, monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
                     capsys: pytest.CaptureFixture[str]) -> None:
    from attitude_predictor.cli import main

    monkeypatch.setattr(t2, "table2", lambda *_a, **_k: result)
    assert main(["paper", "--table", "2"]) == 0
    out = capsys.readouterr().out
    assert "Table 2" in out and "Table 1" not in out
    assert "optimum (minimax over the rows)" in out and "fitted inertia" in out


@pytest.mark.slow
def test_every_start_reaches_the_same_minimum(setup, scenario) -> None:  # type: ignore[no-untyped-def]
    """The default starts (a factor 5 in scale, both orders of Ix, Iy) end at the same
    inertia, the scenario's. Measured: 12-40 table evaluations per start, 113 in all,
    ~20 s CPU with the numerical method (see the README)."""
    fit = t2.fit_inertia(setup=setup)
    assert fit.same_minimum
    assert len(fit.starts) == 1 + len(t2.DEFAULT_STARTS)
    for end in fit.starts:
        assert end.inertia == pytest.approx(scenario.inertia, abs=0.1)
        assert end.residual_rms_arcmin < RMS_BOUND



def test_a_minimum_on_the_triangle_wall_has_infinite_stddev(
        setup, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    """A wrong convention's fit can end on the triangle-inequality wall (Ix = Iy + Iz),
    where the central-difference Jacobian steps outside the physical bodies: the 1-sigma
    is infinite, not an InertiaError."""
    wall = (1000.0, 600.0, 400.0)

    def on_the_wall(start, **_kwargs):  # type: ignore[no-untyped-def]
        return t2.StartResult(start=tuple(start), inertia=wall, residual_rms_arcmin=30.0,
                              evaluations=1, seconds=0.0)

    monkeypatch.setattr(t2, "_fit_one", on_the_wall)
    fit = t2.fit_inertia(setup=setup, starts=[(900.0, 600.0, 400.0)])
    assert fit.inertia == wall and all(math.isinf(v) for v in fit.stddev)
