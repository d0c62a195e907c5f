"""SampledSine: a sinusoidal position command, sampled at the servo period.

The sway of the paper's delay calibration (section 3.2): the host sends the
arm ``y_k = center + amplitude sin(2 pi f t_k + phase)`` at every servo tick
``t_k = k h`` and the servo holds it until the next tick.

Exact to the tick: a sampler at any ``t`` in ``[t_k, t_{k+1})`` sees ``y_k``
(so a plant, or a rig, updating at ``t_k`` uses the command sent at ``t_k``;
a ``ZeroOrderHold`` in front of the plant would add one period). Computed from
the time in an output callback (a few us per evaluation); the plants evaluate
it once per plant step.

Ports:

- output ``command`` (n, rad): ``y_k``, the command in effect.

Args:
    center: (n,) rad, the middle of the sway (and the rest pose).
    amplitude: (n,) rad, per joint (0 for joints that do not sway).
    frequency: f (Hz), > 0.
    period: h (s), the servo period, > 0.
    phase: rad, the sine's phase at t = 0.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

_TICK_EPS = 1e-7  # fraction of a period: a time within this of a tick counts as the tick


class SampledSine(LeafSystem):
    def __init__(self, center, amplitude, frequency: float, period: float, phase: float = 0.0):
        super().__init__()
        c = np.atleast_1d(np.asarray(center, dtype=float))
        a = np.atleast_1d(np.asarray(amplitude, dtype=float))
        if c.ndim != 1 or a.shape != c.shape or not (np.all(np.isfinite(c)) and np.all(np.isfinite(a))):
            raise ValueError(f"SampledSine: center and amplitude must be finite vectors of one size, "
                             f"got {center!r} and {amplitude!r}")
        for name, v in (("frequency", frequency), ("period", period)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SampledSine: {name} must be a finite number > 0, got {v!r}")
        if not math.isfinite(phase):
            raise ValueError(f"SampledSine: phase must be finite, got {phase!r}")
        self.center, self.amplitude = c, a
        self.frequency, self.period, self.phase = float(frequency), float(period), float(phase)
        self.DeclareVectorOutputPort("command", BasicVector(c.size), self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def tick_time(self, t: float) -> float:
        """The tick ``t_k`` whose command is in effect at ``t``."""
        return math.floor(t / self.period + _TICK_EPS) * self.period

    def value(self, t) -> np.ndarray:
        """``y`` at time(s) ``t`` (array of shape ``t.shape + (n,)``), as the port gives it."""
        t = np.asarray(t, dtype=float)
        tk = np.floor(t / self.period + _TICK_EPS) * self.period
        return self.center + self.amplitude * np.sin(2 * np.pi * self.frequency * tk[..., None] + self.phase)

    def _calc(self, context, output):
        tk = self.tick_time(context.get_time())
        output.SetFromVector(self.center + self.amplitude * math.sin(2 * math.pi * self.frequency * tk + self.phase))
