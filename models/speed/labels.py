"""Throttle labels for chunks: the slowest speed the person chose over what a chunk covers.

A chunk runs at one factor, over everything it executes before the next
chunk replaces it, and the person at the throttle answers what they see a
reaction time late (``rtvla.systems.world.throttle_operator``). Labelled
with the factor it ran at, the last chunk of a fast step carries the fast
step's speed into the start of the next, delicate one -- the person's
slow-down arrives a reaction time later, on later chunks -- and a model
trained on those labels enters delicate steps too fast. ``lookahead_min``
labels each chunk with the slowest factor among the chunks requested within
``window`` after it (at least the chunk's own execution): the speed that
was safe for all of it. Taking the minimum only ever slows a
label down, so fast speeds never spill backwards into a slow step.
"""

from __future__ import annotations

import math

import numpy as np


def lookahead_min(t_request, factor, window: float) -> np.ndarray:
    """(N,) labels for one episode's chunks, in time order: chunk ``i``'s is
    the smallest ``factor[j]`` over the chunks ``j`` with ``t_request[i] <=
    t_request[j] <= t_request[i] + window`` (itself included; ``window`` 0:
    its own factor).

    Args:
        t_request: (N,) s, robot time each chunk was requested, non-decreasing.
        factor: (N,) the factor each chunk ran at.
        window: s >= 0.
    """
    if not (math.isfinite(window) and window >= 0):
        raise ValueError(f"label look-ahead window must be a finite number of seconds >= 0, got {window!r}")
    t = np.asarray(t_request, float).reshape(-1)
    f = np.asarray(factor, float).reshape(-1)
    if f.shape != t.shape:
        raise ValueError(f"label look-ahead: t_request and factor must have one value per chunk, got "
                         f"{t.shape}, {f.shape}")
    if t.size and np.any(np.diff(t) < 0):
        raise ValueError("label look-ahead: t_request must be in time order")
    end = np.searchsorted(t, t + window + 1e-9, side="right")
    return np.array([f[i:end[i]].min() for i in range(t.size)])
