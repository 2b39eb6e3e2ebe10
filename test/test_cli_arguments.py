"""Subcommand arguments checked before any work: one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from attitude_predictor.cli import main


@pytest.mark.parametrize("domain", ["300", "233", "-1"])
def test_demo_domain_id_out_of_range(domain: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--domain-id", domain, "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--domain-id must be 0..232" in err and domain in err


def test_demo_domain_from_the_environment(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "999")
    assert main(["demo", "--no-plot"]) == 2
    assert "ROS_DOMAIN_ID" in capsys.readouterr().err


def test_bench_json_folder_refused_before_the_run(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A folder (or a missing folder) as --json OUT fails at once, not after the bench."""
    import attitude_predictor.bench as bench

    def no_run(*_args: object, **_kwargs: object) -> dict[str, object]:
        raise AssertionError("the bench ran before its output was checked")

    original = bench.run_bench
    bench.run_bench = no_run  # type: ignore[assignment]
    try:
        assert main(["bench", "--quick", "--json", str(tmp_path)]) == 2
        assert "is a folder" in capsys.readouterr().err
        assert main(["bench", "--quick", "--json", str(tmp_path / "no" / "b.json")]) == 2
        assert "does not exist" in capsys.readouterr().err
    finally:
        bench.run_bench = original


def test_bench_one_section_writes_only_its_keys(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    import json

    import attitude_predictor.bench as bench

    def no_run(*_args: object, **_kwargs: object) -> dict[str, object]:
        raise AssertionError("--section ran the whole bench")

    monkeypatch.setattr(bench, "run_bench", no_run)
    figures = {"covariance_forecast_overhead": 3.5,
               "covariance_forecast_overhead_detail": {"cases": {}}}
    monkeypatch.setitem(bench.SECTION_NAMES, "uncertainty", lambda _config: dict(figures))
    out = tmp_path / "b.json"
    assert main(["bench", "--quick", "--section", "uncertainty", "--json", str(out)]) == 0
    assert json.loads(out.read_text()) == figures
    assert "covariance_forecast_overhead" in capsys.readouterr().out


def _hostile(tmp_path: Path) -> dict[str, Path]:
    deep = tmp_path / "deep.yaml"
    deep.write_text("inertia: " + "[" * 20_000 + "]" * 20_000 + "\n")
    lines = ["l0: &l0 [" + ", ".join(["1.0"] * 9) + "]"]
    lines += [f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]" for k in range(1, 9)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\ninertia: *l8\ninitial_rates: [0, 0, 1]\n"
                    "duration: 1\n")
    return {"deep": deep, "bomb": bomb}


@pytest.mark.parametrize("kind", ["deep", "bomb"])
@pytest.mark.parametrize("command", [
    ["propagate", "--step", "1", "--scenario"],
    ["paper", "--table", "1", "--scenario"],
    ["paper", "--table", "2", "--scenario"],
    ["demo", "--no-plot", "--scenario"],
    ["record", "{out}", "--scenario"],
])
def test_hostile_scenario_is_one_line_and_exit_2(tmp_path: Path, kind: str,
                                                 command: list[str],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A 20,000-deep list (a RecursionError traceback unbounded) or an alias bomb of 9
    levels x 9 anchors (minutes and gigabytes unbounded): one line, exit 2."""
    path = _hostile(tmp_path)[kind]
    argv = [a.format(out=tmp_path / "out") for a in command] + [str(path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert ("deeper than" if kind == "deep" else "expands to more") in err
