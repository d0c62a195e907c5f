"""TemporalRetimer: gives each chunk step a duration; the waypoints stay put.

Server side, after the ``SpeedAdapter``. It turns the adapter's factors into
reference durations (``dt_demo / factor``) and hands them, with the chunk, to
a retiming method of ``rtvla.models.retiming`` (``uniform`` -- the baseline
squeeze; ``paper_qp`` -- the paper's QP; ``accel_sqp`` -- least squared true
joint acceleration and jerk; ``toppra`` -- time-optimal, a reference). The
result is a ``TimedChunk``: the chunk untouched, plus step durations. The
client's ``ChunkExecutor`` resamples it onto its servo grid by linear
interpolation between the waypoints at their retimed times
(``Retiming.resample`` is the same operation); a chunk starts where the plan
it continues will be (the policy starts it at the prefix end) and ends on
its last waypoint, so there is no position jump or hold at a handover.

Velocity at a handover (``splice_aware``, default on; used by ``accel_sqp``,
the one method with an entry condition): a chunk is entered at the velocity
of the plan it is spliced into. The retimer remembers the ``TimedChunk`` it
sent last and passes the velocity of that chunk's step at the new chunk's
``s_start`` (``plan_velocity``) as ``v_start``, so the retimed chunk starts at
the speed the executor is running at. This assumes the executor is running
the previous chunk (true unless it rejected it); without a previous chunk
(the first one) the reference velocity is used. The memory is a record in
the context, cleared at initialisation, keyed by chunk id, so evaluating the
output again for the same chunk gives the same answer.

The method object (with its OSQP solvers, set up once per chunk size) belongs
to this system: give every diagram its own ``TemporalRetimer``.

What the server does with a chunk it cannot retime (it must not stop):

- a non-finite waypoint, or fewer than two waypoints: the chunk goes out
  unretimed, with the uniform squeeze's durations ``dt_demo / factor`` (none
  for a single waypoint), and ``method`` says ``"uniform (fallback: ...)"``;
  the executor then rejects it with its own clear message
  (``ChunkExecutor.validate``) and keeps the plan it is running.
- limits that cannot hold for this chunk (``InfeasibleRetimingError``: a
  step too long to run within ``dt_max`` at ``v_max``), or a QP solver that
  gives no answer (``SolverFailedError``): the uniform squeeze's durations,
  ``method`` ``"uniform (fallback: infeasible limits)"`` (``"... solver
  failed)"``), and a warning on the ``rtvla.systems.server.temporal_retimer`` logger.

Configuration errors still raise ``ValueError`` at once: an unknown method
or option, bad limits, speed factors for another chunk, the wrong number of
factors, or a factor that is not finite and > 0.

Ports:

- input  ``chunk`` (abstract ``ActionChunk`` or ``None``).
- input  ``speed_factors`` (abstract ``SpeedProfile`` or ``None``).
- output ``timed_chunk`` (abstract ``TimedChunk`` or ``None``).

Args:
    method: a key of ``rtvla.models.retiming.METHODS``.
    limits: ``RetimingLimits`` (default ``RetimingLimits()``); the uniform squeeze
        ignores them.
    splice_aware: enter each chunk at the previous chunk's velocity (above).
    **options: the method's own options (e.g. ``keep_duration`` for
        ``accel_sqp``).
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rtvla.models.retiming import (
    METHODS,
    AccelSqp,
    InfeasibleRetimingError,
    RetimingLimits,
    SolverFailedError,
    make_method,
    reference_durations,
)
from rtvla.systems.messages import TimedChunk

_log = logging.getLogger(__name__)


def plan_velocity(tc: TimedChunk, s: float) -> np.ndarray | None:
    """Joint velocity (rad/s) of ``tc``'s retimed, linearly interpolated path
    at demonstration time ``s``: its step containing ``s``; None if ``s`` is
    outside the chunk or the chunk cannot be used."""
    w = tc.chunk.waypoints
    dt = tc.step_durations
    if w.shape[0] < 2 or dt.shape != (w.shape[0] - 1,) or not np.all(np.isfinite(w)):
        return None
    demo = tc.demo_times
    if not (demo[0] - 1e-12 <= s < demo[-1]):
        return None
    i = min(int(np.searchsorted(demo, s, side="right")) - 1, dt.size - 1)
    return (w[i + 1] - w[i]) / dt[i]


def _same_chunk(a, b) -> bool:
    return a is b or (a.chunk_id == b.chunk_id and a.request_id == b.request_id and a.t_start == b.t_start
                      and a.s_start == b.s_start and a.waypoints.shape == b.waypoints.shape
                      and np.array_equal(a.waypoints, b.waypoints, equal_nan=True))


class TemporalRetimer(LeafSystem):
    def __init__(self, method: str = "uniform", limits: RetimingLimits | None = None,
                 splice_aware: bool = True, **options):
        super().__init__()
        if method not in METHODS:
            raise ValueError(f"TemporalRetimer: method must be one of {sorted(METHODS)}, got {method!r}")
        try:
            self._method = make_method(method, limits, **options)
        except ValueError as e:
            raise ValueError(f"TemporalRetimer: {e}") from None
        self.method = method
        self.limits = self._method.limits
        self.splice_aware = bool(splice_aware)
        self._accepts_v_start = isinstance(self._method, AccelSqp) and self._method.boundary == "reference"
        self._chunk = self.DeclareAbstractInputPort("chunk", AbstractValue.Make(None))
        self._factors = self.DeclareAbstractInputPort("speed_factors", AbstractValue.Make(None))
        # The chunks sent, by id (the last two), like ChunkExecutor's splice
        # log: a cache entry that is never computed, so its value stays writable.
        self._sent = self.DeclareCacheEntry(
            "sent_chunks", ValueProducer(allocate=lambda: AbstractValue.Make({}),
                                         calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareInitializationPublishEvent(self._on_initialize)
        self.DeclareAbstractOutputPort(
            "timed_chunk", lambda: AbstractValue.Make(None), self._calc,
            prerequisites_of_calc={self._chunk.ticket(), self._factors.ticket()})

    def _sent_chunks(self, context) -> dict:
        return self._sent.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()

    def _on_initialize(self, context):
        self._sent_chunks(context).clear()

    def retime(self, chunk, factors, previous: TimedChunk | None = None) -> TimedChunk:
        """The ``TimedChunk`` for ``chunk`` (an ``ActionChunk``) and its
        per-step speed ``factors`` (H-1,), as the output port computes it;
        ``previous``: the chunk the plan is running (see ``splice_aware``)."""
        factors = np.asarray(factors, dtype=float)
        w = chunk.waypoints
        if factors.shape != (max(w.shape[0] - 1, 0),):
            raise ValueError(f"TemporalRetimer: chunk {chunk.chunk_id} has {w.shape[0]} waypoints, so it needs "
                             f"{w.shape[0] - 1} speed factors, got {factors.shape}")
        if w.shape[0] < 2:
            return TimedChunk(chunk=chunk, step_durations=np.zeros(0), speed_factors=factors,
                              method="uniform (fallback: fewer than 2 waypoints)")
        dt_ref = reference_durations(chunk.dt_demo, factors)  # ValueError naming a bad factor
        if not np.isfinite(w).all():
            return TimedChunk(chunk=chunk, step_durations=dt_ref, speed_factors=factors,
                              method="uniform (fallback: non-finite waypoints)")
        v_start = None
        if previous is not None and self._accepts_v_start:
            v_start = plan_velocity(previous, chunk.s_start)
            if v_start is not None and v_start.shape != (w.shape[1],):
                v_start = None
        try:
            if v_start is not None:
                r = self._method.retime(w, dt_ref, v_start=v_start)
            else:
                r = self._method.retime(w, dt_ref)
        except (InfeasibleRetimingError, SolverFailedError) as e:
            _log.warning("TemporalRetimer: chunk %d sent with the uniform squeeze's durations: %s",
                         chunk.chunk_id, e)
            why = "infeasible limits" if isinstance(e, InfeasibleRetimingError) else "solver failed"
            return TimedChunk(chunk=chunk, step_durations=dt_ref, speed_factors=factors,
                              method=f"uniform (fallback: {why})")
        return TimedChunk(chunk=chunk, step_durations=r.step_durations, speed_factors=factors, method=r.method)

    def _calc(self, context, output):
        chunk = self._chunk.Eval(context)
        profile = self._factors.Eval(context)
        if chunk is None or profile is None:
            output.set_value(None)
            return
        if profile.chunk_id != chunk.chunk_id:
            raise ValueError(f"TemporalRetimer: speed factors are for chunk {profile.chunk_id}, "
                             f"but the chunk is {chunk.chunk_id}")
        sent = self._sent_chunks(context)
        tc = sent.get(chunk.chunk_id)
        if tc is None or not _same_chunk(tc.chunk, chunk):
            previous = sent.get(chunk.chunk_id - 1) if self.splice_aware else None
            tc = self.retime(chunk, profile.factors, previous)
            sent[chunk.chunk_id] = tc
            for k in [k for k in sent if k < chunk.chunk_id - 1]:
                del sent[k]
        output.set_value(tc)
