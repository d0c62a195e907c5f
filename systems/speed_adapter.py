"""SpeedAdapter: how much faster than the demonstration each chunk step may run.

Server side. The baseline is a constant factor for every step (the "uniform
speed-up" every study compares against); a learned adapter (from human
throttle data) replaces ``speed_model`` and may use observation features.

Ports:

- input  ``chunk`` (abstract ``ActionChunk`` or ``None``).
- output ``speed_factors`` (abstract ``SpeedProfile`` or ``None``): (H-1,)
  factors for the chunk's steps; ``None`` while there is no chunk.

Args:
    factor: the constant speed-up factor (> 0; 1 = demonstration speed).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.systems.messages import SpeedProfile


class SpeedAdapter(LeafSystem):
    def __init__(self, factor: float = 1.0):
        super().__init__()
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"SpeedAdapter: factor must be a finite number > 0, got {factor!r}")
        self.factor = float(factor)
        self._chunk = self.DeclareAbstractInputPort("chunk", AbstractValue.Make(None))
        self.DeclareAbstractOutputPort(
            "speed_factors", lambda: AbstractValue.Make(None), self._calc,
            prerequisites_of_calc={self._chunk.ticket()})

    def speed_model(self, chunk) -> np.ndarray:
        """(H-1,) factors for ``chunk``; the baseline is constant."""
        return np.full(chunk.horizon - 1, self.factor)

    def _calc(self, context, output):
        chunk = self._chunk.Eval(context)
        output.set_value(None if chunk is None else SpeedProfile(chunk.chunk_id, self.speed_model(chunk)))
