r"""The servo's first-order lag, the model every part of rtvla shares.

A position servo that holds its target ``y`` for one servo period ``h`` moves
the joint as the continuous first-order lag ``q' = (y - q) / tau``, so at the
ticks::

    q[k+1] = a q[k] + (1 - a) y[k],   a = exp(-h / tau)

and, between ticks, ``q(t + s) = e^{-s/tau} q(t) + (1 - e^{-s/tau}) y``
(``decay`` and ``rise``). Its response to ``sin(w t_k)`` at ``z = exp(j w h)``
is ``H = (1 - a) / (z - a)``: gain ``lag_gain``, phase lag ``lag_phase``
``psi = w h + atan2(a sin(w h), 1 - a cos(w h))``; on a ramp it trails by
``ramp_lag = h / (1 - a) = tau + h/2 + O(h^2 / tau)``.

Arithmetic: a scalar goes through ``math`` and an array through numpy
(``math.exp`` and ``np.exp`` may differ in the last bit), as each user did
before these functions were shared, so results are unchanged to the bit.
"""

from __future__ import annotations

import math

import numpy as np

# The arm's servo (the paper's platform): its lag time constant and the
# servo period, 250 Hz. Every default tau and servo period in rtvla is one
# of these two names.
DEFAULT_TAU = 0.15  # s
DEFAULT_SERVO_PERIOD = 0.004  # s


def decay(s, tau):
    """``e^{-s/tau}``: the part of the position at ``t`` left at ``t + s``
    (``s`` and ``tau`` in s; scalars or arrays)."""
    if np.ndim(s) == 0 and np.ndim(tau) == 0:
        return math.exp(-s / tau)
    return np.exp(-np.asarray(s, dtype=float) / tau)


def rise(s, tau):
    """``1 - e^{-s/tau}``: the part of a held target reached after ``s``
    (``-expm1``: exact for ``s`` much shorter than ``tau``)."""
    if np.ndim(s) == 0 and np.ndim(tau) == 0:
        return -math.expm1(-s / tau)
    return -np.expm1(-np.asarray(s, dtype=float) / tau)


def pole(period, tau):
    """``a = exp(-h / tau)``: the lag's discrete pole at servo period ``h``."""
    return decay(period, tau)


def prediction(horizon: int, a: float) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, G)``, ``(N+1,)`` and ``(N+1, N)``: the positions ``q_0 .. q_N``
    the lag gives from ``q_0`` under commands ``y_0 .. y_{N-1}``,
    ``q = phi q_0 + G y``."""
    N = int(horizon)
    phi = a ** np.arange(N + 1)
    G = np.zeros((N + 1, N))
    for j in range(1, N + 1):
        G[j, :j] = (1 - a) * a ** np.arange(j - 1, -1, -1)
    return phi, G


def lag_phase(tau: float, omega: float, h: float) -> float:
    """psi (rad): phase lag of the positions behind the commands at ``omega`` (rad/s)."""
    a = pole(h, tau)
    th = omega * h
    return th + math.atan2(a * math.sin(th), 1 - a * math.cos(th))


def lag_gain(tau: float, omega: float, h: float) -> float:
    """``|H|`` at ``omega`` (rad/s)."""
    a = pole(h, tau)
    th = omega * h
    return (1 - a) / math.sqrt(1 - 2 * a * math.cos(th) + a * a)


def ramp_lag(tau: float, h: float) -> float:
    """The lag's steady delay on a ramp, ``h / (1 - a)`` (s)."""
    return h / (1 - pole(h, tau))
