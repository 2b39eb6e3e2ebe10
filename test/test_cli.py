"""The attitude-predictor command line (in-process)."""

from __future__ import annotations

import json

import pytest

from attitude_predictor.cli import main


def test_propagate_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["propagate", "--inertia", "100", "120", "150", "--omega0", "0.02", "-0.01", "1",
               "--torque", "0.1", "-0.05", "0.02", "--times", "0", "1", "2", "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["omega"]) == 3 and data["method_used"] == "perturbation"
    assert data["omega"][0] == pytest.approx([0.02, -0.01, 1.0])


def test_propagate_table_and_schedule(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["propagate", "--inertia", "100", "120", "150", "--omega0", "0", "0", "1",
               "--torque-step", "1", "0.1", "0", "0", "--horizon", "2", "--step", "0.5",
               "--attitude-order", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 7  # header, 5 rows, summary
    assert "method perturbation" in out


@pytest.mark.parametrize(("argv", "match"), [
    (["--inertia", "100", "120", "300", "--omega0", "0", "0", "1", "--times", "1"], "triangle"),
    (["--inertia", "100", "120", "150", "--times", "1"], "--omega0"),
    (["--inertia", "100", "120", "150", "--omega0", "0", "0", "1"], "--times"),
    (["--scenario", "/nonexistent.yaml", "--times", "1"], "cannot read"),
])
def test_propagate_errors_one_line(argv: list[str], match: str,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["propagate", *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err


def test_paper_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [round(r["eq45_rpm"], 2) for r in rows] == [-0.67, -1.47]


_BODY = ["--inertia", "100", "120", "150"]


@pytest.mark.parametrize(("argv", "match"), [
    (["--inertia", "1e-300", "1e-300", "1e-300", "--omega0", "0.1", "0", "1", "--torque",
      "0.1", "0", "0", "--horizon", "10"], "steps"),
    ([*_BODY, "--omega0", "0", "0", "1", "--horizon", "1e12"], "--step"),
    ([*_BODY, "--omega0", "0", "0", "1", "--horizon", "1", "--step", "1e-13"], "--step"),
    ([*_BODY, "--omega0", "0.02", "0", "1", "--torque", "0.1", "0", "0.02", "--times",
      "1e12"], "segments"),
])
def test_propagate_budgets_one_line(argv: list[str], match: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Work beyond the budgets (numerical steps, output times, segments) is refused before
    it is done: one line, exit 2, no traceback, no warnings."""
    assert main(["propagate", *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err, err


@pytest.mark.parametrize("argv", [
    ["--inertia", "100", "100", "100", "--omega0", "0.1", "0", "1"],
    [*_BODY, "--omega0", "0", "0", "1e-300"],
])
def test_propagate_json_is_valid_without_a_spin(argv: list[str],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """eps is undefined (no spin, or a symmetric body): the JSON says null and why."""
    assert main(["propagate", *argv, "--times", "0", "1", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out, parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))
    assert data["eps"] is None and "eps" in data["eps_note"] and data["valid"] is False


def test_accuracy_chained_periods_bounded(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["accuracy", "--chained-periods", "100000000"]) == 2
    err = capsys.readouterr().err
    assert "--chained-periods" in err and err.count("\n") == 1
