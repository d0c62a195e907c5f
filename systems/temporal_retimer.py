"""TemporalRetimer: gives each chunk step a duration; the waypoints stay put.

Server side, after the ``SpeedAdapter``. It turns the adapter's factors into
reference durations and hands them to a retiming method from
``rtvla.models.retiming`` (the baseline ``uniform`` squeeze; the paper's QP
plugs in by name). The result is a ``TimedChunk`` that the client's executor
resamples onto its servo grid.

Ports:

- input  ``chunk`` (abstract ``ActionChunk`` or ``None``).
- input  ``speed_factors`` (abstract ``SpeedProfile`` or ``None``).
- output ``timed_chunk`` (abstract ``TimedChunk`` or ``None``).

Args:
    method: a key of ``rtvla.models.retiming.METHODS``.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rtvla.models.retiming import METHODS
from rtvla.systems.messages import TimedChunk


class TemporalRetimer(LeafSystem):
    def __init__(self, method: str = "uniform"):
        super().__init__()
        if method not in METHODS:
            raise ValueError(f"TemporalRetimer: method must be one of {sorted(METHODS)}, got {method!r}")
        self.method = method
        self._retime = METHODS[method]
        self._chunk = self.DeclareAbstractInputPort("chunk", AbstractValue.Make(None))
        self._factors = self.DeclareAbstractInputPort("speed_factors", AbstractValue.Make(None))
        self.DeclareAbstractOutputPort(
            "timed_chunk", lambda: AbstractValue.Make(None), self._calc,
            prerequisites_of_calc={self._chunk.ticket(), self._factors.ticket()})

    def _calc(self, context, output):
        chunk = self._chunk.Eval(context)
        profile = self._factors.Eval(context)
        if chunk is None or profile is None:
            output.set_value(None)
            return
        if profile.chunk_id != chunk.chunk_id:
            raise ValueError(f"TemporalRetimer: speed factors are for chunk {profile.chunk_id}, "
                             f"but the chunk is {chunk.chunk_id}")
        r = self._retime(chunk.waypoints, chunk.dt_demo, profile.factors)
        output.set_value(TimedChunk(chunk=chunk, step_durations=r.step_durations,
                                    speed_factors=profile.factors, method=r.method))
