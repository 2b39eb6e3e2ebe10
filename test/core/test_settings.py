"""PropagationSettings: one definition of the settings, defaults and rules."""

from __future__ import annotations

import argparse
import inspect
import math

import numpy as np
import pytest

from attitude_predictor.core import propagation, settings
from attitude_predictor.core.batch import propagate_batch
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.propagation import Propagator, propagate
from attitude_predictor.core.settings import DEFAULT_SETTINGS, PropagationSettings


def test_signatures_take_their_defaults_from_the_settings_object() -> None:
    for fn in (propagate, Propagator):
        parameters = inspect.signature(fn).parameters
        for name in settings.SETTING_NAMES:
            assert parameters[name].default == getattr(DEFAULT_SETTINGS, name), (fn, name)


@pytest.mark.parametrize(("given", "message"), [
    ({"method": "rk4"}, "method must be one of perturbation, numerical"),
    ({"rate_order": 9}, "rate_order must be an integer 0..2"),
    ({"attitude_order": 1.0}, "attitude_order must be an integer"),
    ({"rectify_interval": 0.0}, "rectify_interval must be > 0 s"),
    ({"spin_axis": "w"}, "spin_axis must be None, auto, x, y or z"),
    ({"eps_max": math.inf}, "eps_max must be a finite number > 0"),
])
def test_bad_settings_are_refused_everywhere_with_the_same_message(
        given: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PropagationSettings(**given)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=message):
        Propagator([1.0, 2.0, 3.0], **given)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=message):
        propagate([1.0, 2.0, 3.0], [0.0, 0.0, 1.0], [0, 0, 0, 1], [0, 0, 0], [0.0, 1.0],
                  **given)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=message):
        propagate_batch([1.0, 2.0, 3.0], [[0.0, 0.0, 1.0]], [0, 0, 0, 1], [0, 0, 0],
                        [0.0, 1.0], **given)


def test_normalised_settings_are_equal_and_one_cache_entry() -> None:
    a = PropagationSettings(spin_axis="auto", rate_order=np.int64(2), eps_max=1)
    assert a == PropagationSettings(eps_max=1.0)
    assert hash(a) == hash(PropagationSettings(eps_max=1.0))
    assert a.spin_axis is None and isinstance(a.rate_order, int) and a.eps_max == 1.0
    p1 = propagation._propagator([1.0, 2.0, 3.0], {"spin_axis": "auto"})
    p2 = propagation._propagator([1.0, 2.0, 3.0], DEFAULT_SETTINGS)
    assert p1 is p2 and p1.settings == DEFAULT_SETTINGS


def test_cli_flags_come_from_the_settings() -> None:
    parser = argparse.ArgumentParser()
    settings.add_arguments(parser)
    assert settings.from_arguments(parser.parse_args([])) == DEFAULT_SETTINGS
    parsed = settings.from_arguments(parser.parse_args(
        ["--method", "numerical", "--rate-order", "1", "--attitude-order", "0",
         "--rectify-interval", "inf", "--spin-axis", "y", "--eps-max", "0.1"]))
    assert parsed == PropagationSettings(method="numerical", rate_order=1, attitude_order=0,
                                         rectify_interval=math.inf, spin_axis="y",
                                         eps_max=0.1)


def test_predictor_configuration_builds_the_settings() -> None:
    config = PredictorConfig()
    built = config.propagation_settings()
    assert built.rate_order == config.rate_order and built.eps_max == config.eps_max
    assert config.make_propagator().settings == built
