"""When a perturbation segment is used: one definition for Python and compiled loops.

A segment of the chained perturbation solution is used when the largest zeroth-order
transverse rate over the spin rate (``eps``, eq. 17) and the relative spin change of
the axial torque over the segment (``axial``, ``|Tz| dt / (Iz Omega)``, eqs. 11, 20)
are both at most ``eps_max`` and every coefficient of its rectification is finite;
otherwise it is integrated numerically.
"""

from __future__ import annotations

from numba.extending import register_jitable

__all__ = ["segment_valid"]


@register_jitable(inline="always")
def segment_valid(eps: float, axial: float, finite: bool, eps_max: float) -> bool:
    """Whether a perturbation segment with these measures may be used."""
    return eps <= eps_max and axial <= eps_max and finite
