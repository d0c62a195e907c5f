"""SpeedThrottle: a person's throttle on the speed model's prediction, under the cap.

Server side, between the ``SpeedAdapter`` and the ``TemporalRetimer``: each
chunk's per-step factors are multiplied by the throttle (clipped to
``[1/bound, bound]``: the throttle changes the speed by at most ``bound``
relative to the model's prediction, paper section 5.2), then clipped to the
absolute ``cap`` relative to the demonstration (3x-4x in the paper), which
holds whatever the model and the throttle say. The throttle comes from a
person (``rtvla.systems.world.keyboard_throttle``) or their model
(``rtvla.systems.world.throttle_operator``); it is read when the chunk's
factors are evaluated, i.e. when the client takes the chunk.

Ports:

- input  ``speed_factors`` (abstract ``SpeedProfile`` or ``None``): the model's.
- input  ``throttle`` (1): the multiplier.
- output ``speed_factors`` (abstract ``SpeedProfile`` or ``None``): the
  throttled, capped factors.

Args:
    bound: the throttle's range factor (>= 1).
    cap: the absolute cap on any factor (> 0).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.systems.messages import SpeedProfile


def throttled(factors, throttle: float, bound: float, cap: float) -> np.ndarray:
    """``min(factors * clip(throttle, 1/bound, bound), cap)``. A non-finite
    throttle counts as 1 (no change) and a factor that is not a finite
    number > 0 as 1x (the demonstration's pace), so that nothing non-finite,
    stopped or above the cap passes."""
    t = float(throttle) if math.isfinite(throttle) else 1.0
    t = min(max(t, 1.0 / bound), bound)
    f = np.asarray(factors, float)
    f = np.where(np.isfinite(f) & (f > 0), f, 1.0) * t
    return np.minimum(f, cap)


class SpeedThrottle(LeafSystem):
    def __init__(self, bound: float, cap: float):
        super().__init__()
        if not (isinstance(bound, (int, float)) and math.isfinite(bound) and bound >= 1):
            raise ValueError(f"SpeedThrottle: bound must be a finite number >= 1, got {bound!r}")
        if not (isinstance(cap, (int, float)) and math.isfinite(cap) and cap > 0):
            raise ValueError(f"SpeedThrottle: cap must be a finite number > 0, got {cap!r}")
        self.bound, self.cap = float(bound), float(cap)
        self._factors = self.DeclareAbstractInputPort("speed_factors", AbstractValue.Make(None))
        self._throttle = self.DeclareVectorInputPort("throttle", 1)
        self.DeclareAbstractOutputPort(
            "speed_factors", lambda: AbstractValue.Make(None), self._calc,
            prerequisites_of_calc={self._factors.ticket(), self._throttle.ticket()})

    def _calc(self, context, output):
        profile = self._factors.Eval(context)
        if profile is None:
            output.set_value(None)
            return
        f = throttled(profile.factors, self._throttle.Eval(context)[0], self.bound, self.cap)
        output.set_value(SpeedProfile(profile.chunk_id, f))
