"""ChunkExecutor: the client's plan -- splices chunks in and feeds the controller.

Client side. It holds the current time-stamped plan, resampled onto the servo
grid, and every servo tick:

1. if the server has published a new chunk, fetches the ``TimedChunk``,
   validates it and splices it into the plan (modes, resampling and the
   splice: ``rtvla.models.chunk_plan``; paper, sections 1 and 3.1);
2. outputs the reference over the controller's horizon for the next tick,
   padded with the plan's last sample where the plan is shorter;
3. asks for the next chunk when at most ``trigger_remaining`` s of plan is
   left (or the execution horizon ``execute_demo`` is reached) and no request
   is outstanding, predicting the latency as ``latency_estimate`` says
   (``rtvla.models.latency_estimate``);
4. pauses (``pause``, ``rtvla.models.chunk_pause``) when no chunk has come
   ``pause_after`` past the tick one was due and the plan is running out: it
   brakes the plan to rest along its path, asks again from there, and
   resumes on the next answer from that point;
5. declares a policy timeout when a request has been outstanding (pauses
   included) for more than ``deadline`` s: it finishes its plan, holds its last
   sample, sends no further request and rejects later chunks;
   ``status.policy_timeout`` says so (the task monitor fails the episode with
   cause "policy timeout"). A real client would wait for an operator here.

A chunk the validator refuses (``check_chunk``: shape, non-finite values,
outside the joint range, time going backwards), one that answers a request a
pause superseded, or one too long for the plan buffer is rejected with its
reason: with ``on_invalid_chunk="reject"`` (default) the plan is not touched,
the rejection is counted in ``status`` and recorded in the splice log
(``splice_log(context)``) and the next request goes out; ``"raise"`` stops
the simulation with an ``InvalidChunkError``.

Timing: the update at tick ``t_k`` writes the reference for ``t_{k+1}``, which
the servo samples at ``t_{k+1}``: the state output adds no lag. Ports:

- input  ``timed_chunk`` (abstract ``TimedChunk`` or ``None``): the server's newest chunk.
- input  ``chunk_id`` (1): the server's newest chunk's id (0 = none), read while a request is outstanding.
- output ``reference`` ((N+1) n, rad): ``r_0 .. r_N`` for ticks ``t_{k+1} .. t_{k+1+N}``, sample-major.
- output ``request`` (4 + n): see ``RequestLayout``.
- output ``status`` (13 + n): ``STATUS_FIELDS``, then ``r_0`` (n). All outputs are state output ports.

Args: those of ``rtvla.models.chunk_plan.PlanSettings``, in that order; ``chunk_horizon``: the
H every chunk must have (0: any); ``pause``: a ``PauseSettings``; ``latency_estimate``: a ``LatencyEstimate``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rtvla.models.chunk_pause import PauseSettings, begin_pause, pause_index, rest_request, resume as resume_plan
from rtvla.models.chunk_plan import (PLAN_META, InvalidChunkError, check_chunk, deadline_index, initial_meta,
                                     plan_settings, request_tick, splice, trigger_index)
from rtvla.models.latency_estimate import LatencyEstimate, initial_state, predict, record as record_trip
from rtvla.systems.messages import RequestLayout, TimedChunk


# status = STATUS_FIELDS, then r_0 (n): the next tick's reference, repeated for the log.
STATUS_FIELDS = ("active_chunk_id", "plan_remaining", "s", "holding", "n_splices",
                 "n_rejected", "request_id", "last_splice_late", "last_splice_jump", "policy_timeout",
                 "paused", "n_pauses", "predicted_latency")
# Their indices, for the hot path (module constants need no attribute lookup).
(_ACTIVE_CHUNK_ID, _PLAN_REMAINING, _S, _HOLDING, _N_SPLICES, _N_REJECTED, _REQUEST_ID, _LAST_SPLICE_LATE,
 _LAST_SPLICE_JUMP, _POLICY_TIMEOUT, _PAUSED, _N_PAUSES, _PREDICTED) = range(len(STATUS_FIELDS))


class ChunkExecutor(LeafSystem):
    STATUS_FIELDS = STATUS_FIELDS
    # The plan's metadata: ``rtvla.models.chunk_plan.PLAN_META``.
    _T0, _LAST, _SEEN, _TRIGGER, _ANSWERED, _NEXT, _DEADLINE, _PAUSE, _T_ACTIVE, _ACCEPT = range(len(PLAN_META))
    _M = len(PLAN_META)
    _NS = len(STATUS_FIELDS)

    def __init__(self, num_joints: int, period: float, horizon: int, capacity: int,
                 trigger_remaining: float, predicted_latency: float, initial_q,
                 on_invalid_chunk: str = "reject", execute_demo: float = 0.0, mode: str = "rtc",
                 deadline: float = math.inf, position_limits=None, chunk_horizon: int = 0,
                 pause: PauseSettings | None = None, latency_estimate: LatencyEstimate | None = None):
        super().__init__()
        cfg = plan_settings(num_joints, period, horizon, capacity, trigger_remaining, predicted_latency, initial_q,
                            on_invalid_chunk, execute_demo, mode, deadline, position_limits)
        self.chunk_horizon, self.pause = int(chunk_horizon), pause or PauseSettings()
        self.latency_estimate = latency_estimate or LatencyEstimate()
        n = self.num_joints = cfg.num_joints
        self.period = h = cfg.period
        self.horizon, self.capacity = cfg.horizon, cfg.capacity
        self.trigger_remaining, self.execute_demo = cfg.trigger_remaining, cfg.execute_demo
        self.predicted_latency, self.deadline = cfg.predicted_latency, cfg.deadline
        self.on_invalid_chunk, self.mode, self.position_limits = cfg.on_invalid_chunk, cfg.mode, cfg.position_limits
        self.initial_q = q0 = cfg.initial_q
        # Plan rows: capacity, plus N + 1 rows of padding repeating the last sample (the horizon
        # is one slice); offsets of the s and q rows and the window length, for the hot path.
        self._rows = self.capacity + self.horizon + 1
        self._inv_h = 1.0 / h
        self._s0 = self._M
        self._q0 = self._M + self._rows
        self._window = (self.horizon + 1) * n
        self._hot = (self._q0, self._s0, n, self._window, h, self._inv_h)

        self._timed = self.DeclareAbstractInputPort("timed_chunk", AbstractValue.Make(None))
        self._chunk_id = self.DeclareVectorInputPort("chunk_id", 1)
        plan0, ref0, req0, status0 = self._initial_state(q0)
        # The plan, [meta (M) | s (rows) | q (rows x n)], is one numpy array held as abstract
        # state and updated *in place* by the tick: Drake copies a leaf's whole discrete state
        # into and out of every update, and the plan (~5k values) made those copies a fifth of
        # the loop's instructions (callgrind). Safe: nothing else reads it, discrete updates are
        # never rolled back, a clone deep-copies it. One array: the hot path pays per pybind call.
        self._plan = self.DeclareAbstractState(AbstractValue.Make(plan0))
        self._ref, self._req, self._status = (self.DeclareDiscreteState(v) for v in (ref0, req0, status0))
        # Measured round trips (rtvla.models.latency_estimate), updated in place per chunk.
        self._trips = self.DeclareAbstractState(AbstractValue.Make(initial_state(self.latency_estimate.window)))
        for name, group in (("reference", self._ref), ("request", self._req), ("status", self._status)):
            self.DeclareStateOutputPort(name, group)
        # The splice log lives in the context, like VectorLogSink's log.
        self._log = self.DeclareCacheEntry(
            "splice_log", ValueProducer(allocate=lambda: AbstractValue.Make([]), calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._tick)

    def _initial_state(self, q0):
        # One sample (padded): rest at q0, demonstration time 0.
        plan = np.concatenate([initial_meta(), np.zeros(self._rows), np.tile(q0, self._rows)])
        status = np.concatenate([np.zeros(len(self.STATUS_FIELDS)), q0])
        status[_HOLDING], status[_PREDICTED] = 1.0, self.predicted_latency
        return plan, np.tile(q0, self.horizon + 1), np.zeros(RequestLayout.size(self.num_joints)), status

    def _views(self, x):
        """(meta, s, q) views into the plan group: (M,), (rows,), (rows, n)."""
        rows = self._rows
        return x[:self._M], x[self._s0:self._q0], x[self._q0:].reshape(rows, self.num_joints)

    def set_initial_q(self, context, q) -> None:
        """Start (this executor's ``context``) at rest at ``q``."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"ChunkExecutor.set_initial_q: q must be {self.num_joints} finite values, got {q!r}")
        plan, *groups = self._initial_state(q)
        context.SetAbstractState(self._plan, plan)
        context.SetAbstractState(self._trips, initial_state(self.latency_estimate.window))
        for group, value in zip((self._ref, self._req, self._status), groups):
            context.SetDiscreteState(group, value)

    def splice_log(self, context) -> list:
        """Records of every chunk received this episode (dicts), in order."""
        return list(self._log_list(context))

    def _log_list(self, context) -> list:
        # Like VectorLogSink's log: a cache entry never computed ("out of date": writable), never overwritten.
        return self._log.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()

    def _on_initialize(self, context, discrete_state):
        self._log_list(context).clear()

    def validate(self, tc: TimedChunk, t_active: float = -math.inf) -> None:
        """Raise ``InvalidChunkError`` saying what is wrong with ``tc``, if anything
        (``check_chunk``; ``t_active``: the executing chunk's start)."""
        if not isinstance(tc, TimedChunk):
            raise InvalidChunkError(f"expected a TimedChunk, got {type(tc).__name__}")
        check_chunk(tc.chunk_id, tc.chunk.waypoints, tc.step_durations, tc.chunk.t_start, self.num_joints,
                    self.chunk_horizon, self.position_limits, tc.chunk.t_request, t_active)

    def _tick(self, context, discrete_state):
        # Hot path (every servo tick): a pybind call costs more than a slice, a slice more than
        # a scalar, so the common case is four pybind calls, two slice copies and a few scalars:
        # the plan is padded, its metadata read in one go, the plan index counted, the next
        # request's tick found once per chunk.
        x = context.get_abstract_state(self._plan).get_value()  # updated in place, see __init__
        # A chunk only answers a request: the notification (an input Eval, ~10k instructions) is
        # read only while one is outstanding (trigger = +inf; also after a timeout).
        if x.item(self._TRIGGER) == math.inf and self._chunk_id.Eval(context).item(0) > x.item(self._SEEN) + 0.5:
            self._receive(context, discrete_state, x, discrete_state.get_mutable_value(self._status),
                          context.get_time())
        _, last, _, trigger, _, j, deadline, pause = x[:8].tolist()
        q0, s0, n, window, h, _ = self._hot
        j = int(j) + 1  # plan index of the next tick
        x[self._NEXT] = j
        status = discrete_state.get_mutable_value(self._status)
        if j >= pause and j < deadline:  # no chunk came (module doc): before the reference is read
            last = self._pause(context, discrete_state, x, status, j)
        last = int(last)
        k = j if j < last else last
        a = q0 + k * n
        ref = discrete_state.get_mutable_value(self._ref)
        ref[:] = x[a:a + window]
        status[_PLAN_REMAINING] = (last - k) * h
        status[_S] = x[s0 + k]
        status[_HOLDING] = 1.0 if j >= last else 0.0
        status[self._NS:] = ref[:n]  # r_0
        if j >= trigger:  # nothing outstanding and the plan is running out
            self._request(context, discrete_state, x, context.get_time(), status)
        elif j >= deadline:  # the outstanding request is too old
            x[self._DEADLINE] = x[self._PAUSE] = math.inf
            x[self._TRIGGER] = math.inf  # no further request: hold (see module doc)
            status[_POLICY_TIMEOUT] = 1.0

    def _update_trigger(self, x, status, s_from: float | None = None) -> None:
        """Set the plan index from which the next request goes out (``chunk_plan.trigger_index``),
        or +inf while a request is outstanding; ``s_from``: the new chunk's demonstration start."""
        meta = x[:self._M]
        # A request outstanding, or timed out:
        if meta[self._ANSWERED] < status[_REQUEST_ID] - 0.5 or status[_POLICY_TIMEOUT] > 0.5:
            meta[self._TRIGGER] = math.inf
            return
        meta[self._TRIGGER] = trigger_index(int(meta[self._LAST]), x[self._s0:self._q0], self.period, self._inv_h,
                                            self.trigger_remaining, self.mode, self.execute_demo, s_from)

    def _request(self, context, discrete_state, x, t, status):
        meta, plan_s, plan_q = self._views(x)
        h = self.period
        t0, last = float(meta[self._T0]), int(meta[self._LAST])
        status[_PREDICTED] = latency = predict(context.get_abstract_state(self._trips).get_value(),
                                               self.latency_estimate, self.predicted_latency)
        js, t_start = request_tick(self.mode, t, t0, h, latency)
        row = min(js, last)
        self._send(discrete_state, status, t, t_start, plan_s[row], plan_q[row])
        meta[self._TRIGGER] = math.inf  # outstanding until a chunk answers it
        if self.deadline < math.inf:  # plan index of the tick at which it times out
            meta[self._DEADLINE] = deadline_index(t, t0, h, self.deadline)
        if self.pause.pause_after > 0:
            meta[self._PAUSE] = pause_index(max(js, int(round((t - t0) / h)) + 1), last, h, self.pause.pause_after,
                                            self.trigger_remaining)

    def _send(self, discrete_state, status, t, t_start, s_start, q_start):
        status[_REQUEST_ID] += 1.0
        L, req = RequestLayout, discrete_state.get_mutable_value(self._req)
        req[L.REQUEST_ID], req[L.T_REQUEST], req[L.T_START], req[L.S_START] = status[_REQUEST_ID], t, t_start, s_start
        req[L.Q_START:] = q_start

    def _pause(self, context, discrete_state, x, status, j) -> int:
        """No chunk came in time: brake to rest along the plan (once), then ask again from there
        every ``pause_after`` (the deadline counts from the first request). Returns the last row."""
        meta, plan_s, plan_q = self._views(x)
        if status[_PAUSED] < 0.5:  # the pause begins
            begin_pause(meta, plan_s, plan_q, j, self.period, self.pause.acceleration, status[_REQUEST_ID],
                        self.capacity - 1)
            status[_PAUSED] = 1.0
            status[_N_PAUSES] += 1.0
        self._send(discrete_state, status, context.get_time(),
                   *rest_request(meta, plan_s, plan_q, j, self.period, self.pause.pause_after))
        return int(meta[self._LAST])

    def _receive(self, context, discrete_state, x, status, t):
        new_id = int(self._chunk_id.Eval(context)[0] + 0.5)
        meta = x[:self._M]
        tc = self._timed.Eval(context)
        meta[self._SEEN] = new_id
        entry = {"chunk_id": new_id, "t_received": t}
        if tc is not None:
            meta[self._ANSWERED] = max(meta[self._ANSWERED], tc.chunk.request_id)
            if meta[self._ANSWERED] >= status[_REQUEST_ID] - 0.5:
                meta[self._DEADLINE] = meta[self._PAUSE] = math.inf  # the outstanding request is answered
            if tc.chunk.request_id >= meta[self._ACCEPT] - 0.5:  # not an answer a pause gave up on
                record_trip(context.get_abstract_state(self._trips).get_value(), t - tc.chunk.t_request,
                            tc.chunk.request_id)
            entry.update(request_id=tc.chunk.request_id, t_request=tc.chunk.t_request,
                          t_answer=tc.chunk.t_answer, t_start=tc.chunk.t_start, timed_chunk=tc)
        try:
            if tc is None:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent none")
            if tc.chunk_id != new_id:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent chunk {tc.chunk_id}")
            if status[_POLICY_TIMEOUT] > 0.5:
                raise InvalidChunkError(f"chunk {new_id} came after the policy deadline "
                                        f"({self.deadline} s) had passed: holding")
            if tc.chunk.request_id < meta[self._ACCEPT] - 0.5:
                raise InvalidChunkError(f"chunk {new_id} answers request {tc.chunk.request_id}, superseded by "
                                        f"request {int(meta[self._ACCEPT])} (a pause)")
            self.validate(tc, meta[self._T_ACTIVE])
            entry.update(self._splice(x, tc, t + self.period, resume=status[_PAUSED] > 0.5))
            meta[self._T_ACTIVE] = tc.chunk.t_start
            if status[_PAUSED] > 0.5:  # resumed
                status[_PAUSED] = 0.0
                resume_plan(meta, status[_REQUEST_ID])
            status[_ACTIVE_CHUNK_ID] = new_id
            status[_N_SPLICES] += 1.0
            status[_LAST_SPLICE_LATE], status[_LAST_SPLICE_JUMP] = entry["late"], entry["jump"]
            entry["rejected"] = ""
        except InvalidChunkError as e:
            entry["rejected"] = str(e)
            status[_N_REJECTED] += 1.0
            self._update_trigger(x, status)
            self._log_list(context).append(entry)
            if self.on_invalid_chunk == "raise":
                raise
            return
        self._update_trigger(x, status, tc.chunk.s_start)
        self._log_list(context).append(entry)

    def _splice(self, x, tc: TimedChunk, t_next: float, resume: bool = False) -> dict:
        meta, plan_s, plan_q = self._views(x)
        total, record = splice(plan_s, plan_q, float(meta[self._T0]), int(meta[self._LAST]), t_next, self.period,
                               self.capacity, self.mode, self.execute_demo, self.position_limits, tc, resume)
        meta[self._T0] = t_next
        meta[self._LAST] = total - 1
        meta[self._NEXT] = -1.0  # this tick's update is for t_next, plan row 0
        return record
