"""The servo's lag model and its frequency response, for identifying tau.

The MPC and ``LagPlant`` model the position servo as the discrete first-order
lag ``q[k+1] = a q[k] + (1 - a) y[k]``, ``a = exp(-h / tau)``, with ``y[k]``
the command sent at the tick ``t_k`` and ``q[k]`` the position at ``t_k``. A
continuous first-order lag behind a command held for one period (a real
servo) has exactly this response at the ticks. At ``z = exp(j w h)``::

    H = (1 - a) / (z - a)

so a sinusoidal command ``sin(w t_k)`` gives positions ``|H| sin(w t_k - psi)``
with ``psi = w h + atan2(a sin(w h), 1 - a cos(w h))``. The phase ``psi`` (or
the gain ``|H|``) measured at one frequency gives ``a`` and so ``tau``.

``t_motion`` (the paper's constant delay on linear motion, the ramp lag) of
this model is ``h / (1 - a) = tau + h/2 + O(h^2 / tau)``; at a sway frequency
``w`` the measured phase delay is ``psi / w``, which is below the ramp lag
for a first-order lag (``atan(w tau) / w < tau``).
"""

from __future__ import annotations

import math

from scipy.optimize import brentq


def lag_phase(tau: float, omega: float, h: float) -> float:
    """psi (rad): phase lag of the positions behind the commands at w."""
    a = math.exp(-h / tau)
    th = omega * h
    return th + math.atan2(a * math.sin(th), 1 - a * math.cos(th))


def lag_gain(tau: float, omega: float, h: float) -> float:
    """|H| at w."""
    a = math.exp(-h / tau)
    th = omega * h
    return (1 - a) / math.sqrt(1 - 2 * a * math.cos(th) + a * a)


def ramp_lag(tau: float, h: float) -> float:
    """The model's steady delay on a ramp, ``h / (1 - a)`` (s)."""
    return h / (1 - math.exp(-h / tau))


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
