"""The settings of a propagation, their defaults and rules, defined once.

:class:`PropagationSettings` is what :class:`~attitude_predictor.core.propagation.
Propagator`, :func:`~attitude_predictor.core.propagation.propagate`,
:func:`~attitude_predictor.core.batch.propagate_batch` and the command line take:
building one validates every field (``ValueError`` naming the setting, the rule and
the value) and normalises it (``spin_axis="auto"`` is ``None``, numbers are floats and
ints), so two equal objects propagate the same way and serve as a cache key.
:func:`add_arguments` / :func:`from_arguments` make the CLI flags from the fields.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from attitude_predictor.core.series.perturbation import MAX_ATTITUDE_ORDER, MAX_RATE_ORDER

__all__ = [
    "DEFAULT_SETTINGS",
    "METHODS",
    "SETTING_NAMES",
    "SPIN_AXES",
    "PropagationSettings",
    "add_arguments",
    "from_arguments",
]

Method = Literal["perturbation", "numerical"]
METHODS = ("perturbation", "numerical")
SPIN_AXES = ("auto", "x", "y", "z")


def _positive(value: object, name: str, rule: str, *, allow_inf: bool) -> float:
    """``value`` as a float > 0 (finite unless ``allow_inf``), else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be {rule}; got {value!r}")
    number = float(value)
    if not (number > 0.0 and (allow_inf or math.isfinite(number))):
        raise ValueError(f"{name} must be {rule}; got {value!r}")
    return number


def _order(value: object, name: str, top: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            0 <= value <= top):
        raise ValueError(f"{name} must be an integer 0..{top}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class PropagationSettings:
    """How a propagation runs (validated and normalised on construction).

    ``method``: ``"perturbation"`` (the series, numerical fallback outside validity) or
    ``"numerical"`` (compiled DOP853 throughout). ``rate_order``, ``attitude_order``:
    perturbation orders of the rates and the attitude. ``rectify_interval``: restart the
    solution from its own state this often, s (``None``: one nutation period of each
    segment; ``math.inf``: never). ``spin_axis``: ``None`` (``"auto"``: the principal
    axis with the largest rate component) or the body axis ``"x"``, ``"y"``, ``"z"``.
    ``eps_max``: the largest transverse rate over spin rate (and relative axial spin
    change) a perturbation segment may have.
    """

    method: Method = "perturbation"
    rate_order: int = 2
    attitude_order: int = 2
    rectify_interval: float | None = None
    spin_axis: str | None = None
    eps_max: float = 0.2

    def __post_init__(self) -> None:
        if not (isinstance(self.method, str) and self.method in METHODS):
            raise ValueError(f"method must be one of {', '.join(METHODS)}; got {self.method!r}")
        rate = _order(self.rate_order, "rate_order", MAX_RATE_ORDER)
        attitude = _order(self.attitude_order, "attitude_order", MAX_ATTITUDE_ORDER)
        if not (self.spin_axis is None or (isinstance(self.spin_axis, str)
                                           and self.spin_axis in SPIN_AXES)):
            raise ValueError(f"spin_axis must be None, auto, x, y or z; got {self.spin_axis!r}")
        interval = (None if self.rectify_interval is None else _positive(
            self.rectify_interval, "rectify_interval",
            "> 0 s, None (one nutation period) or inf", allow_inf=True))
        eps_max = _positive(self.eps_max, "eps_max", "a finite number > 0", allow_inf=False)
        for name, value in (("rate_order", rate), ("attitude_order", attitude),
                            ("rectify_interval", interval),
                            ("spin_axis", None if self.spin_axis == "auto" else self.spin_axis),
                            ("eps_max", eps_max)):
            object.__setattr__(self, name, value)

    def as_kwargs(self) -> dict[str, Any]:
        """The settings as keyword arguments of ``propagate``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


DEFAULT_SETTINGS = PropagationSettings()
SETTING_NAMES = tuple(f.name for f in fields(PropagationSettings))

_HELP = {
    "method": "perturbation (numerical fallback outside validity) or numerical",
    "rate_order": "perturbation order of the rates",
    "attitude_order": "perturbation order of the attitude",
    "rectify_interval": "seconds between restarts (default one nutation period; inf: never)",
    "spin_axis": "body axis of the spin (auto: largest rate component)",
    "eps_max": "largest transverse rate / spin rate of a perturbation segment",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The settings as CLI flags (``--method``, ``--rate-order``, ...), defaults from
    :data:`DEFAULT_SETTINGS`."""
    d = DEFAULT_SETTINGS
    parser.add_argument("--method", choices=METHODS, default=d.method, help=_HELP["method"])
    parser.add_argument("--rate-order", type=int, default=d.rate_order,
                        choices=range(MAX_RATE_ORDER + 1), help=_HELP["rate_order"])
    parser.add_argument("--attitude-order", type=int, default=d.attitude_order,
                        choices=range(MAX_ATTITUDE_ORDER + 1), help=_HELP["attitude_order"])
    parser.add_argument("--rectify-interval", type=float, default=d.rectify_interval,
                        help=_HELP["rectify_interval"])
    parser.add_argument("--spin-axis", choices=SPIN_AXES,
                        default="auto" if d.spin_axis is None else d.spin_axis,
                        help=_HELP["spin_axis"])
    parser.add_argument("--eps-max", type=float, default=d.eps_max, help=_HELP["eps_max"])


def from_arguments(args: argparse.Namespace) -> PropagationSettings:
    """The settings of parsed :func:`add_arguments` flags (validated)."""
    return PropagationSettings(**{name: getattr(args, name) for name in SETTING_NAMES})
