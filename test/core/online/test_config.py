"""PredictorConfig as a parameter table: every field's row, the table-driven rules, the
coupled rules and their one message style."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from attitude_predictor.core.online import PARAMETERS, ConfigError, PredictorConfig
from attitude_predictor.core.online.config import COUPLED_RULES

ROW_KEYS = {"kind", "description", "minimum", "maximum", "read_only", "physics", "unit",
            "choices", "above", "finite", "length"}


def test_every_field_has_a_complete_row() -> None:
    for f in dataclasses.fields(PredictorConfig):
        assert set(f.metadata) == ROW_KEYS, f.name
        assert f.metadata["description"], f.name
    assert [s.name for s in PARAMETERS] == [f.name for f in dataclasses.fields(PredictorConfig)]
    spec = {s.name: s for s in PARAMETERS}
    assert spec["rectification"].choices == ("reset", "weighted", "filter")
    assert spec["forecast_horizon"].unit == "s" and not spec["forecast_horizon"].physics
    assert spec["inertia"].physics and spec["jump_confirmations"].default == 3


@pytest.mark.parametrize("f", [f for f in dataclasses.fields(PredictorConfig)
                               if f.metadata["kind"] == "float"], ids=lambda f: f.name)
def test_every_float_row_refuses_nan_and_what_is_below_its_minimum(f: Any) -> None:
    for bad in (math.nan, f.metadata["minimum"] - 1.0):
        with pytest.raises(ConfigError) as info:
            PredictorConfig.from_mapping({f.name: bad})
        message = str(info.value)
        assert message.startswith(f"{f.name}: must be ") and ", got " in message, message
    if f.metadata["finite"]:
        with pytest.raises(ConfigError, match=f"^{f.name}: must be a finite number"):
            PredictorConfig.from_mapping({f.name: math.inf})


@pytest.mark.parametrize("f", [f for f in dataclasses.fields(PredictorConfig)
                               if f.metadata["kind"] == "int"], ids=lambda f: f.name)
def test_every_int_row_refuses_what_is_outside_its_range(f: Any) -> None:
    for bad in (f.metadata["minimum"] - 1, f.metadata["maximum"] + 1):
        with pytest.raises(ConfigError, match=f"^{f.name}: must be an integer "
                                              f"{f.metadata['minimum']}.."):
            PredictorConfig.from_mapping({f.name: bad})


@pytest.mark.parametrize(("changes", "name", "partner"), [
    ({"stale_warn_after": 10.0, "stale_error_after": 5.0}, "stale_error_after",
     "stale_warn_after"),
    ({"time_jump_threshold": 0.5}, "time_jump_threshold", "max_command_latency"),
    ({"spin_rate_min": 2.0, "spin_rate_max": 1.0}, "spin_rate_max", "spin_rate_min"),
    ({"forecast_step": 20.0}, "forecast_step", "forecast_horizon"),
])
def test_a_coupled_rule_names_its_partner_and_says_to_set_both(
        changes: dict[str, Any], name: str, partner: str) -> None:
    with pytest.raises(ConfigError) as info:
        PredictorConfig.from_mapping(changes)
    message = str(info.value)
    assert message.startswith(f"{name}: must be ") and partner in message
    assert "in one call" in message and "\n" not in message


def test_a_coupled_change_is_valid_when_made_in_one_call() -> None:
    c = PredictorConfig.from_mapping({"stale_warn_after": 10.0, "stale_error_after": 20.0})
    assert (c.stale_warn_after, c.stale_error_after) == (10.0, 20.0)
    assert len(COUPLED_RULES) == 4
