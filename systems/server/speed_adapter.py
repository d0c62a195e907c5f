"""SpeedAdapter: how much faster than the demonstration each chunk step may run.

Server side. The baseline is a constant factor for every step (the "uniform
speed-up" every study compares against).

A second baseline, ``schedule``: a piecewise-constant factor over the
demonstration time ``s`` (e.g. one factor for a task's transit phases and
another for its precise ones, from the demonstration's phase annotations):
the hand-made "speed up where it is safe" that a learned adapter must beat.
Step ``i`` of a chunk takes the factor at its midpoint ``s_start + (i + 1/2)
dt_demo``.

Learned (``model``): a speed model (``rtvla.models.speed``: the regression
or the failure-rate model) gives one factor per chunk from the chunk's
features (``rtvla.models.speed.features.chunk_features``: the chunk, its
request, the reading and perception it was made from); every step of the
chunk runs at ``clip(factor * model.factor(features), min(1, factor),
cap)``. ``factor`` (``speed.factor``) thus scales the model's output (1 =
as learned); ``cap`` (relative to the demonstration) always holds, whatever
the model says; a non-finite or non-positive model output counts as 1
(demonstration speed).

Ports:

- input  ``chunk`` (abstract ``ActionChunk`` or ``None``).
- output ``speed_factors`` (abstract ``SpeedProfile`` or ``None``): (H-1,)
  factors for the chunk's steps; ``None`` while there is no chunk.

Args:
    factor: the constant speed-up factor (> 0; 1 = demonstration speed);
        with a model, the multiplier of its output.
    schedule: optional ``(ends, factors)``: ``factors[i]`` (> 0) applies for
        ``s`` in ``[ends[i-1], ends[i])`` (``ends`` increasing, s), and
        ``factor`` past the last end.
    model: optional speed model (``.factor(features) -> float``); not with
        ``schedule``.
    cap: with a model, the largest factor over the demonstration (> 0).
    kinematics: a ``ToolKinematics`` for the features (made if not given).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.models.arm_kinematics import ToolKinematics
from rtvla.models.speed.features import chunk_features
from rtvla.systems.messages import SpeedProfile


class SpeedAdapter(LeafSystem):
    def __init__(self, factor: float = 1.0, schedule=None, model=None, cap: float = math.inf, kinematics=None):
        super().__init__()
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"SpeedAdapter: factor must be a finite number > 0, got {factor!r}")
        self.factor = float(factor)
        self.schedule = None
        if schedule is not None:
            ends, factors = (np.asarray(v, dtype=float) for v in schedule)
            if ends.ndim != 1 or factors.shape != ends.shape or ends.size == 0:
                raise ValueError(f"SpeedAdapter: schedule must be (ends, factors) of equal length >= 1, "
                                 f"got shapes {ends.shape}, {factors.shape}")
            if not (np.all(np.isfinite(ends)) and np.all(np.diff(ends) > 0)):
                raise ValueError(f"SpeedAdapter: schedule ends must be finite and increasing, got {ends.tolist()}")
            if not np.all(np.isfinite(factors) & (factors > 0)):
                raise ValueError(f"SpeedAdapter: schedule factors must be finite numbers > 0, "
                                 f"got {factors.tolist()}")
            self.schedule = (ends, np.append(factors, self.factor))
        if model is not None and schedule is not None:
            raise ValueError("SpeedAdapter: give a schedule or a model, not both")
        if not (isinstance(cap, (int, float)) and cap > 0 and not math.isnan(cap)):
            raise ValueError(f"SpeedAdapter: cap must be a number > 0, got {cap!r}")
        self.model = model
        self.cap = float(cap)
        self._kin = None
        if model is not None:
            self._kin = kinematics or ToolKinematics()
        self._chunk = self.DeclareAbstractInputPort("chunk", AbstractValue.Make(None))
        self.DeclareAbstractOutputPort(
            "speed_factors", lambda: AbstractValue.Make(None), self._calc,
            prerequisites_of_calc={self._chunk.ticket()})

    def learned_factor(self, raw: float) -> float:
        """The factor a chunk runs at when the model says ``raw``."""
        raw = float(raw)
        if not (math.isfinite(raw) and raw > 0):
            raw = 1.0
        return min(max(self.factor * raw, min(1.0, self.factor)), self.cap)

    def speed_model(self, chunk) -> np.ndarray:
        """(H-1,) factors for ``chunk``: constant, from the schedule, or from the model."""
        if self.model is not None:
            raw = self.model.factor(chunk_features(chunk, self._kin))
            return np.full(chunk.horizon - 1, self.learned_factor(raw))
        if self.schedule is None:
            return np.full(chunk.horizon - 1, self.factor)
        ends, factors = self.schedule
        mid = chunk.s_start + chunk.dt_demo * (np.arange(chunk.horizon - 1) + 0.5)
        return factors[np.searchsorted(ends, mid, side="right")]

    def _calc(self, context, output):
        chunk = self._chunk.Eval(context)
        output.set_value(None if chunk is None else SpeedProfile(chunk.chunk_id, self.speed_model(chunk)))
