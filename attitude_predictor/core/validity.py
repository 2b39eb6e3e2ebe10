"""The validity rule of one perturbation segment: where the solution is used.

A segment (one restart of the solution, Sec. 2.2) is propagated with the perturbation
solution only if all of these hold; otherwise it is integrated numerically and the
result is flagged ``valid = False``:

* ``eps <= eps_max``: the largest zeroth-order transverse rate over the spin rate;
* ``eps / (2 K) <= 2 eps_max`` where ``K < 1/2``: the attitude series (eq. 36) is a
  series in ``w x`` with ``w = 1 / (2 K)`` (its forcing is ``(i w / sqrt k)(1/z)(k x
  +/- i y)``), so its expansion parameter is ``eps w``, not ``eps``; near an axis of
  symmetry (K small) the attitude series stops converging long before the rates do,
  and its error estimate (the next order) would understate the error. The factor 2
  is measured: up to ``eps w = 0.5`` every near-symmetric case's estimate was within 3x
  of the true error, a case at 0.51 was at 0.24x, one at 2.6 at 0.08x;
* ``axial_spin_change <= eps_max``: the axial torque's relative spin change over the
  segment, ``|Tz| dt / (Iz Omega)`` (eqs. 11, 20), the other small quantity;
* every coefficient finite, the spin rate positive and ``K >= MIN_NUTATION_RATIO``
  (checked by the caller).
"""

from __future__ import annotations

from numba.extending import register_jitable

__all__ = ["ATTITUDE_FACTOR", "attitude_parameter", "segment_is_valid"]

ATTITUDE_FACTOR = 2.0  # attitude_parameter <= ATTITUDE_FACTOR * eps_max


@register_jitable(inline="always")
def attitude_parameter(eps: float, big_k: float) -> float:
    """The attitude series' expansion parameter ``eps * max(1, 1 / (2 K))``."""
    return eps * max(1.0, 0.5 / big_k)


@register_jitable(inline="always")
def segment_is_valid(eps: float, axial_spin_change: float, big_k: float, eps_max: float,
                     finite: bool) -> bool:
    """The rule in the module doc (eps, attitude parameter, axial spin change, finite);
    one definition for Python and the compiled chain."""
    return (finite and eps <= eps_max and axial_spin_change <= eps_max
            and attitude_parameter(eps, big_k) <= ATTITUDE_FACTOR * eps_max)
