"""ReadingFaults: joint readings that are not delivered, or repeat the last one.

Added after the ``ProprioSensor`` only when ``faults.reading_drop`` or
``faults.reading_stale`` is on (the sensor itself is made of Drake's C++
primitives for speed; without these faults the diagram has no such leaf).
The reading stamped ``t_k = k h`` is index ``k`` of the seeded per-item draws
(``rtvla.models.faults``):

- *drop*: the reading is not delivered: the output keeps the last delivered
  reading, with its own older stamp;
- *stale* (when not dropped): the driver repeats the last delivered ``q``
  under the new stamp ``t_k``.

Ports:

- input  ``reading`` (1 + n): the sensor's ``[stamp, q...]``.
- output ``reading`` (1 + n): what is delivered; computed from the input and
  the state, so it adds no delay (the input has no feedthrough).

State (discrete, updated every servo period ``h``): the last delivered
reading and the newest index seen; ``fault_events`` rebuilds the events from
that index and the draws.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from rtvla.models.arguments import positive_finite, whole_number
from rtvla.models.faults import FaultEvent, fault_hits


class ReadingFaults(LeafSystem):
    def __init__(self, num_joints: int, period: float, seed: int, drop_rate: float, stale_rate: float):
        super().__init__()
        self.num_joints = n = whole_number(num_joints, "ReadingFaults: num_joints", 1)
        self.period = positive_finite(period, "ReadingFaults: period")
        self.seed, self.drop_rate, self.stale_rate = int(seed), float(drop_rate), float(stale_rate)
        self._in = self.DeclareVectorInputPort("reading", 1 + n)
        # [last delivered reading (1 + n), newest index seen]
        self._state = self.DeclareDiscreteState(np.zeros(2 + n))
        self.DeclareVectorOutputPort("reading", 1 + n, self._calc)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def index(self, stamp: float) -> int:
        return int(round(stamp / self.period))

    def code(self, k: int) -> str:
        """What happens to reading ``k``: "drop", "stale" or "" (delivered); reading 0 is always delivered."""
        if k <= 0:
            return ""
        if fault_hits(self.seed, "reading_drop", k, self.drop_rate):
            return "drop"
        return "stale" if fault_hits(self.seed, "reading_stale", k, self.stale_rate) else ""

    def set_initial_reading(self, context, reading) -> None:
        """Start (this system's ``context``) having delivered ``reading`` (``[stamp, q...]``)."""
        context.SetDiscreteState(np.concatenate([reading, [self.index(reading[0])]]))

    def _delivered(self, context) -> np.ndarray:
        r = self._in.Eval(context)
        x = context.get_discrete_state_vector().value()
        last = x[:-1]
        k = self.index(r[0])
        if k <= x[-1]:  # not a new reading: already decided at an earlier update
            return last if k == x[-1] else r
        code = self.code(k)
        if code == "drop":
            return last
        if code == "stale":
            return np.concatenate([r[:1], last[1:]])
        return r

    def _calc(self, context, output) -> None:
        output.SetFromVector(self._delivered(context))

    def _update(self, context, discrete_state) -> None:
        newest = max(self.index(self._in.Eval(context)[0]), context.get_discrete_state_vector().value()[-1])
        discrete_state.get_mutable_vector().SetFromVector(np.concatenate([self._delivered(context), [newest]]))

    def fault_events(self, context) -> list[FaultEvent]:
        """A ``FaultEvent`` per dropped or stale reading so far, at its stamp."""
        newest = int(context.get_discrete_state_vector().value()[-1])
        events = []
        for k in range(1, newest + 1):
            code = self.code(k)
            if code:
                t = k * self.period
                events.append(FaultEvent(f"reading_{code}", t, t, f"reading stamped {t:.3f} s: {code}"))
        return events
