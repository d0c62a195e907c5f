"""Identifying tau: the servo lag's frequency response, inverted.

The lag model and its response (``lag_phase``, ``lag_gain``, ``ramp_lag``)
are ``rtvla.models.servo.lag``'s: a sinusoidal command ``sin(w t_k)`` gives
positions ``|H| sin(w t_k - psi)``. The phase ``psi`` (or the gain ``|H|``)
measured at one frequency gives ``a`` and so ``tau``.

``t_motion`` (the paper's constant delay on linear motion, the ramp lag) of
this model is ``h / (1 - a) = tau + h/2 + O(h^2 / tau)``; at a sway frequency
``w`` the measured phase delay is ``psi / w``, which is below the ramp lag
for a first-order lag (``atan(w tau) / w < tau``).
"""

from __future__ import annotations

import math

from scipy.optimize import brentq

from rtvla.models.servo.lag import lag_gain, lag_phase

_TAU_MIN, _TAU_MAX = 1e-6, 1e3


def tau_from_phase(psi: float, omega: float, h: float, what: str = "tip") -> float:
    """The tau whose lag phase at ``omega`` is ``psi`` (rad)."""
    lo, hi = lag_phase(_TAU_MIN, omega, h), lag_phase(_TAU_MAX, omega, h)
    if not lo < psi < hi:
        raise ValueError(f"{what}: a phase lag of {math.degrees(psi):.2f} deg ({psi / omega * 1e3:.2f} ms) at "
                         f"{omega / 2 / math.pi:g} Hz is outside what a first-order servo lag can give "
                         f"({math.degrees(lo):.2f}..{math.degrees(hi):.2f} deg); check the delays and the frequency")
    return brentq(lambda t: lag_phase(t, omega, h) - psi, _TAU_MIN, _TAU_MAX, xtol=1e-12, rtol=1e-12)


def tau_from_gain(gain: float, omega: float, h: float, what: str = "reported") -> float:
    """The tau whose gain at ``omega`` is ``gain``."""
    lo, hi = lag_gain(_TAU_MAX, omega, h), lag_gain(_TAU_MIN, omega, h)
    if not lo < gain < hi:
        raise ValueError(f"{what}: an amplitude ratio of {gain:.5f} at {omega / 2 / math.pi:g} Hz is outside what "
                         f"a first-order servo lag can give ({lo:.5f}..{hi:.5f}); is the reported position in the "
                         f"commanded units?")
    return brentq(lambda t: lag_gain(t, omega, h) - gain, _TAU_MIN, _TAU_MAX, xtol=1e-12, rtol=1e-12)


def propagate(f, x: float, se: float) -> float:
    """Standard error of ``f(x)`` from that of ``x`` (central difference)."""
    if se <= 0:
        return 0.0
    d = se * 1e-3
    return abs(f(x + d) - f(x - d)) / (2 * d) * se
