"""ReadingGuard: the robot host's check for stale joint readings.

Between the reading faults and the reading's consumers (the server's
pairing, the MPC's estimator), only when ``faults.reading_stale`` is on. A
reading bit-identical to the last accepted one while the commands held since
should have moved the arm (``rtvla.models.reading_check.is_stale``) is
treated as dropped: the guard keeps passing on the last accepted reading with
its own older stamp, which the consumers handle as they do a held reading.

The commands "held since": the reading stamped ``t_k`` holds the position at
about ``t_k - t_proprio``, so the guard runs the lag over the commands the
servo sampled at ticks ``j`` with ``k' - D <= j < k - D`` (``k'`` the last
accepted reading's tick, ``D = floor(t_proprio / h)``), from a ring of the
last ``D + 64`` commands (older ones are not replayed).

Ports:

- input  ``reading`` (1 + n): ``[stamp, q...]`` (no feedthrough upstream).
- input  ``command`` (n, rad): the command the servo samples this tick.
- output ``reading`` (1 + n): the accepted reading.

State (discrete, updated every ``h``): ``[accepted reading (1 + n), tick
count, stale readings found, command ring (L n)]``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import positive_finite, whole_number
from rtvla.models.reading_check import is_stale
from rtvla.models.servo.lag import pole

READING_HOLD_TICKS = 64  # ticks of commands kept beyond the reading delay


class ReadingGuard(LeafSystem):
    def __init__(self, num_joints: int, period: float, tau: float, t_proprio: float, resolution: float):
        super().__init__()
        self.num_joints = n = whole_number(num_joints, "ReadingGuard: num_joints", 1)
        self.period = h = positive_finite(period, "ReadingGuard: period")
        self.a = pole(h, positive_finite(tau, "ReadingGuard: tau"))
        self.resolution = positive_finite(resolution, "ReadingGuard: resolution")
        self.delay_ticks = int(math.floor(t_proprio / h + 1e-9))
        self.ring = self.delay_ticks + READING_HOLD_TICKS
        self._reading = self.DeclareVectorInputPort("reading", 1 + n)
        self._command = self.DeclareVectorInputPort("command", n)
        self._state = self.DeclareDiscreteState(np.zeros(3 + n + self.ring * n))
        self.DeclareVectorOutputPort("reading", 1 + n, self._calc)
        self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._update)

    def set_initial_reading(self, context, reading, q) -> None:
        """Start (this system's ``context``) having accepted ``reading``, every past command ``q``."""
        n = self.num_joints
        context.SetDiscreteState(np.concatenate([reading, [0.0, 0.0], np.tile(np.asarray(q, float), self.ring)]))
        assert context.get_discrete_state_vector().size() == 3 + n + self.ring * n

    def _commands(self, x, first: int, end: int) -> np.ndarray:
        """The commands sampled at ticks ``first .. end - 1`` still in the ring (ticks < 0: the rest pose's)."""
        n, count = self.num_joints, int(x[1 + self.num_joints])
        ring = x[3 + n:].reshape(self.ring, n)
        first = max(first, count - self.ring)
        ticks = np.arange(first, max(first, end))
        return ring[np.maximum(ticks, count - self.ring) % self.ring] if ticks.size else ring[:0]

    def _accepted(self, context) -> tuple[np.ndarray, bool]:
        r = self._reading.Eval(context)
        x = context.get_discrete_state_vector().value()
        n, last = self.num_joints, x[:1 + self.num_joints]
        if not r[0] > last[0]:
            return r, False
        k, k_last, D = round(r[0] / self.period), round(last[0] / self.period), self.delay_ticks
        if is_stale(r[1:], last[1:], self._commands(x, k_last - D, k - D), self.a, self.resolution):
            return last, True
        return r, False

    def _calc(self, context, output) -> None:
        output.SetFromVector(self._accepted(context)[0])

    def _update(self, context, discrete_state) -> None:
        n = self.num_joints
        reading, stale = self._accepted(context)
        x = context.get_discrete_state_vector().value().copy()
        count = int(x[1 + n])
        x[:1 + n] = reading
        x[2 + n] += stale
        x[3 + n + (count % self.ring) * n:3 + n + (count % self.ring + 1) * n] = self._command.Eval(context)
        x[1 + n] = count + 1
        discrete_state.get_mutable_vector().SetFromVector(x)

    def stale_found(self, context) -> int:
        """How many readings the guard has treated as stale (each counted once per tick it was current)."""
        return int(context.get_discrete_state_vector().value()[2 + self.num_joints])
