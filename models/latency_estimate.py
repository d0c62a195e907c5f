"""The executor's online estimate of request-to-chunk time.

``executor.latency_estimate: online``: the predicted latency the executor
plans with is a ``quantile`` of the last ``window`` round trips it measured
(request to chunk received), the first request's excluded (a cold start is
no guide to the rest) and so are the answers a pause gave up on (a stall is
the pause's to ride out, not a latency to plan every splice with); until
there are enough for the quantile (``estimate``), the fixed ``predicted_latency``.
``fixed`` (default): always ``predicted_latency``.

State: a numpy array ``[count, r_0 .. r_{window-1}]`` (a ring), updated in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ESTIMATES = ("fixed", "online")


def initial_state(window: int) -> np.ndarray:
    return np.zeros(1 + max(int(window), 1))


def record(state: np.ndarray, round_trip: float, request_id: int) -> None:
    """Add one measured round trip (s) of request ``request_id`` (the first is skipped)."""
    if request_id <= 1:
        return
    c = int(state[0])
    state[1 + c % (state.size - 1)] = round_trip
    state[0] = c + 1


def estimate(state: np.ndarray, quantile: float, fixed: float) -> float:
    """The predicted latency (s): the ``quantile`` of the window, or ``fixed``
    while there are too few round trips for that quantile to mean anything:
    fewer than 1 / (1 - quantile) (10 for 0.9; a full window for 1)."""
    c, size = int(state[0]), state.size - 1
    need = size if quantile >= 1 else min(size, int(math.ceil(1.0 / (1.0 - quantile) - 1e-9)))
    if c < need:
        return fixed
    samples = state[1:1 + min(c, state.size - 1)]
    return float(np.quantile(samples, quantile))


@dataclass(frozen=True)
class LatencyEstimate:
    """How the executor predicts latency (module docstring): ``kind`` (``fixed``
    or ``online``), the ``quantile`` in (0, 1] and the ``window`` (round trips, >= 1)."""

    kind: str = "fixed"
    quantile: float = 0.9
    window: int = 20

    def __post_init__(self):
        if self.kind not in ESTIMATES:
            raise ValueError(f"ChunkExecutor: latency_estimate must be one of {ESTIMATES}, got {self.kind!r}")
        if not (math.isfinite(self.quantile) and 0 < self.quantile <= 1):
            raise ValueError(f"ChunkExecutor: latency quantile must be in (0, 1], got {self.quantile!r}")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise ValueError(f"ChunkExecutor: latency window must be a whole number >= 1, got {self.window!r}")


def predict(state: np.ndarray, settings: LatencyEstimate, fixed: float) -> float:
    """The latency a request is planned with (s): ``fixed``, or the online estimate."""
    return fixed if settings.kind == "fixed" else estimate(state, settings.quantile, fixed)
