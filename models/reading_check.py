"""The stale-reading rule: a repeated joint reading the commands say is impossible.

A driver that repeats its last position under a new stamp looks exactly
like an arm at rest. The one thing that tells them apart is what the arm was
told to do: under the servo's lag ``q[k+1] = a q[k] + (1 - a) y[k]``, an arm
that held ``q`` while the commands ``y`` pulled it away must have moved. So
a reading whose ``q`` is bit-identical to the last accepted one is *stale*
when the lag, run from that ``q`` over the commands held between the two
readings' measurement times, moves some joint by more than the sensor's
resolution (``must_have_moved``); it is then treated as a dropped reading.

It cannot catch a repeat while the arm is (and is told to stay) at rest, nor
one whose predicted motion is below the resolution (a slow start); both are
harmless to a consumer that replays the commands from the reading's stamp.
"""

from __future__ import annotations

import numpy as np


def predicted_motion(q, commands, a: float) -> float:
    """Largest joint motion (rad) of the lag ``q <- a q + (1 - a) y`` from ``q``
    over ``commands`` ((m, n), in the order held; m = 0: none)."""
    q0 = np.asarray(q, dtype=float)
    x = q0.copy()
    for y in np.asarray(commands, dtype=float).reshape(-1, q0.size):
        x = a * x + (1.0 - a) * y
    return float(np.max(np.abs(x - q0))) if x.size else 0.0


def is_stale(q_new, q_last, commands, a: float, resolution: float) -> bool:
    """Whether a reading ``q_new`` bit-identical to the accepted ``q_last`` is
    stale: the commands held since should have moved the arm by more than ``resolution``."""
    return bool(np.array_equal(q_new, q_last) and predicted_motion(q_last, commands, a) > resolution)
