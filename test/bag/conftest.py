"""Shared bags for the bag tests: recorded once per session (a few seconds in all)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from bagtools import DURATION, EXACT, GEOS, NOISY, CliResult

from attitude_predictor.bag.record import record_bag
from attitude_predictor.cli import main
from attitude_predictor.core.scenario import Scenario, load_scenario


@pytest.fixture(scope="session")
def geos() -> Scenario:
    return load_scenario(GEOS)


@pytest.fixture(scope="session")
def bags(tmp_path_factory: pytest.TempPathFactory, geos: Scenario) -> dict[str, Path]:
    """``{"noisy-mcap", "noisy-sqlite3", "exact-mcap", "exact-sqlite3"}`` -> bag folder."""
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for kind, settings in (("noisy", NOISY), ("exact", EXACT)):
        for storage in ("mcap", "sqlite3"):
            path = root / f"{kind}-{storage}"
            record_bag(path, geos, storage=storage, duration=DURATION, settings=settings)
            out[f"{kind}-{storage}"] = path
    return out


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[[Sequence[str]], CliResult]:
    """Run ``attitude-predictor ARGS`` in this process; exit code, stdout, stderr."""
    def run(args: Sequence[str]) -> CliResult:
        capsys.readouterr()
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)
    return run
