"""ChunkExecutor: the client's plan -- splices chunks in and feeds the controller.

Client side. It holds the current time-stamped plan, already resampled onto
the servo grid, and every servo tick:

1. if the server has published a new chunk, fetches the ``TimedChunk``,
   validates it and splices it into the plan (where: see the modes);
2. outputs the reference over the controller's horizon for the next tick,
   padded with the plan's last sample where the plan is shorter;
3. asks for the next chunk when the plan left is at most
   ``trigger_remaining`` seconds (or the execution horizon ``execute_demo``
   is reached) and no request is outstanding;
4. declares a policy timeout when a request has been outstanding for more
   than ``deadline`` seconds: it finishes the plan it has, then holds its
   last sample (which is inside ``position_limits``, every chunk being
   clipped into them), sends no further request and rejects chunks that
   come after that; ``status.policy_timeout`` says so (the task monitor
   fails the episode with cause "policy timeout"). A real client would wait
   for an operator here, not resume on its own.

Modes (``rtc``, ``naive``, ``sync``; paper, sections 1 and 3.1), the
resampling onto the servo grid and the splice: ``rtvla.models.chunk_plan``.

A chunk with a non-finite waypoint or duration, the wrong shape, or one too
long for the plan buffer is rejected with a clear message: with
``on_invalid_chunk="reject"`` (default) the plan already executing is not
touched, the rejection is counted in ``status`` and recorded in the splice
log (``splice_log(context)``) and the next request goes out; with ``"raise"``
the simulation stops with an ``InvalidChunkError``.

Timing: the update at tick ``t_k`` writes the reference for ``t_{k+1}``,
which is what the servo samples at ``t_{k+1}`` (a sampler at an instant sees
the values from before that instant's updates): the state output adds no lag.

Ports:

- input  ``timed_chunk`` (abstract ``TimedChunk`` or ``None``): the server's
  newest chunk; only read when ``chunk_id`` says there is a new one.
- input  ``chunk_id`` (1): the id of the server's newest chunk (0 = none); a
  cheap notification, so the payload is fetched once per chunk. It is read
  only while a request is outstanding (a chunk answers a request; one that
  came unasked would be taken with the next request's answer).
- output ``reference`` ((N+1) n, rad): ``r_0 .. r_N`` for ticks
  ``t_{k+1} .. t_{k+1+N}``, row-major (sample-major).
- output ``request`` (4 + n): see ``RequestLayout``.
- output ``status`` (10 + n): ``STATUS_FIELDS``, then ``r_0`` (n).

All outputs are state output ports (no direct feedthrough).

Args: those of ``rtvla.models.chunk_plan.PlanSettings``, in that order.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rtvla.models.chunk_plan import (InvalidChunkError, check_chunk, deadline_index, plan_settings,
                                     request_tick, splice, trigger_index)
from rtvla.systems.messages import RequestLayout, TimedChunk


# status = STATUS_FIELDS, then r_0 (n): the reference for the next tick,
# repeated from ``reference`` so a log needs no extra system to pick it.
STATUS_FIELDS = ("active_chunk_id", "plan_remaining", "s", "holding", "n_splices",
                 "n_rejected", "request_id", "last_splice_late", "last_splice_jump", "policy_timeout")
# Their indices, for the hot path (module constants need no attribute lookup).
(_ACTIVE_CHUNK_ID, _PLAN_REMAINING, _S, _HOLDING, _N_SPLICES, _N_REJECTED, _REQUEST_ID, _LAST_SPLICE_LATE,
 _LAST_SPLICE_JUMP, _POLICY_TIMEOUT) = range(len(STATUS_FIELDS))


class ChunkExecutor(LeafSystem):
    STATUS_FIELDS = STATUS_FIELDS
    # Plan metadata (the head of the plan group): t0 = time of plan row 0;
    # last = index of the plan's last sample; seen = id of the newest chunk
    # received; trigger = plan index from which the next request goes out
    # (+inf while one is outstanding); answered = newest request id answered;
    # next = plan index of the tick after the last update's (the update at
    # the tick t_k = t0 + (j - 1) h has next = j; a splice rebases it to 0),
    # counted rather than recomputed from the clock on every tick;
    # deadline = plan index at which the outstanding request times out (+inf
    # when none is outstanding).
    _T0, _LAST, _SEEN, _TRIGGER, _ANSWERED, _NEXT, _DEADLINE = range(7)
    _M = 7
    _NS = len(STATUS_FIELDS)

    def __init__(self, num_joints: int, period: float, horizon: int, capacity: int,
                 trigger_remaining: float, predicted_latency: float, initial_q,
                 on_invalid_chunk: str = "reject", execute_demo: float = 0.0, mode: str = "rtc",
                 deadline: float = math.inf, position_limits=None):
        super().__init__()
        cfg = plan_settings(num_joints, period, horizon, capacity, trigger_remaining, predicted_latency, initial_q,
                            on_invalid_chunk, execute_demo, mode, deadline, position_limits)
        n = self.num_joints = cfg.num_joints
        self.period = h = cfg.period
        self.horizon, self.capacity = cfg.horizon, cfg.capacity
        self.trigger_remaining, self.execute_demo = cfg.trigger_remaining, cfg.execute_demo
        self.predicted_latency, self.deadline = cfg.predicted_latency, cfg.deadline
        self.on_invalid_chunk, self.mode, self.position_limits = cfg.on_invalid_chunk, cfg.mode, cfg.position_limits
        self.initial_q = q0 = cfg.initial_q
        # Plan rows: capacity, plus N + 1 rows of padding that repeat the last
        # sample, so the horizon is always one contiguous slice.
        self._rows = self.capacity + self.horizon + 1
        self._inv_h = 1.0 / h
        # Offsets of the plan's s and q rows in the plan group, and the
        # reference window length; precomputed for the hot path.
        self._s0 = self._M
        self._q0 = self._M + self._rows
        self._window = (self.horizon + 1) * n
        self._hot = (self._q0, self._s0, n, self._window, h, self._inv_h)

        self._timed = self.DeclareAbstractInputPort("timed_chunk", AbstractValue.Make(None))
        self._chunk_id = self.DeclareVectorInputPort("chunk_id", 1)
        plan0, ref0, req0, status0 = self._initial_state(q0)
        # The plan, [meta (M) | s (rows) | q (rows x n)], is one numpy array
        # held as abstract state and updated *in place* by the tick: Drake
        # copies a leaf's whole discrete state into and out of every discrete
        # update, and the plan (~5k values) made those copies a fifth of the
        # LagPlant loop's instructions (callgrind). In place is safe: nothing
        # else reads the plan (the outputs are the small groups below),
        # updates are never rolled back in a discrete-only loop, and a Context
        # clone deep-copies it. One array: the hot path pays per pybind call.
        self._plan = self.DeclareAbstractState(AbstractValue.Make(plan0))
        self._ref = self.DeclareDiscreteState(ref0)
        self._req = self.DeclareDiscreteState(req0)
        self._status = self.DeclareDiscreteState(status0)
        self.DeclareStateOutputPort("reference", self._ref)
        self.DeclareStateOutputPort("request", self._req)
        self.DeclareStateOutputPort("status", self._status)
        # The splice log lives in the context, like VectorLogSink's log.
        self._log = self.DeclareCacheEntry(
            "splice_log", ValueProducer(allocate=lambda: AbstractValue.Make([]), calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(h, 0.0, self._tick)

    # ----------------------------------------------------------------- state
    def _initial_state(self, q0):
        n, rows = self.num_joints, self._rows
        # t0, last, seen chunk id, trigger (plan row 0: nothing is outstanding,
        # the one-sample plan has run out), answered request id, next (the
        # first update, at t = t0, is for plan row 1), deadline (none).
        meta = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf])
        plan_s = np.zeros(rows)  # one sample (padded): rest at q0, demonstration time 0
        plan_q = np.tile(q0, rows)
        ref = np.tile(q0, self.horizon + 1)
        req = np.zeros(RequestLayout.size(n))
        status = np.concatenate([np.zeros(len(self.STATUS_FIELDS)), q0])
        status[_HOLDING] = 1.0
        return np.concatenate([meta, plan_s, plan_q]), ref, req, status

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
        for group, value in zip((self._ref, self._req, self._status), groups):
            context.SetDiscreteState(group, value)

    def splice_log(self, context) -> list:
        """Records of every chunk received this episode (dicts), in order."""
        return list(self._log_list(context))

    def _log_list(self, context) -> list:
        # Like VectorLogSink's log: a cache entry that is never computed (so it
        # stays "out of date", which is what makes its value writable) and
        # that Drake never overwrites, since nothing is its prerequisite.
        return self._log.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()

    def _on_initialize(self, context, discrete_state):
        self._log_list(context).clear()

    def validate(self, tc: TimedChunk) -> None:
        """Raise ``InvalidChunkError`` saying what is wrong with ``tc``, if anything."""
        if not isinstance(tc, TimedChunk):
            raise InvalidChunkError(f"expected a TimedChunk, got {type(tc).__name__}")
        check_chunk(tc.chunk_id, tc.chunk.waypoints, tc.step_durations, tc.chunk.t_start, self.num_joints)

    # ------------------------------------------------------------------ tick
    def _tick(self, context, discrete_state):
        # Hot path (every servo tick): a pybind call costs more than a numpy
        # slice, a slice more than a scalar, so the common case is four pybind
        # calls, two slice copies and a few scalars: the horizon is one slice
        # (the plan is padded), the metadata is read in one go, the plan index
        # is counted (the clock is read only when a chunk arrives or a request
        # goes out), and the next request's tick is found once per chunk.
        x = context.get_abstract_state(self._plan).get_value()  # updated in place, see __init__
        # A chunk only comes in answer to a request, so the notification is
        # read only while one is outstanding (trigger = +inf; also after a
        # timeout, to reject late answers): an input Eval is ~10k instructions.
        if x.item(self._TRIGGER) == math.inf and self._chunk_id.Eval(context).item(0) > x.item(self._SEEN) + 0.5:
            self._receive(context, discrete_state, x, discrete_state.get_mutable_value(self._status),
                          context.get_time())
        _, last, _, trigger, _, j, deadline = x[:self._M].tolist()
        q0, s0, n, window, h, _ = self._hot
        last = int(last)
        j = int(j) + 1  # plan index of the next tick
        x[self._NEXT] = j
        k = j if j < last else last
        a = q0 + k * n
        ref = discrete_state.get_mutable_value(self._ref)
        ref[:] = x[a:a + window]
        status = discrete_state.get_mutable_value(self._status)
        status[_PLAN_REMAINING] = (last - k) * h
        status[_S] = x[s0 + k]
        status[_HOLDING] = 1.0 if j >= last else 0.0
        status[self._NS:] = ref[:n]  # r_0
        if j >= trigger:  # nothing outstanding and the plan is running out
            self._request(discrete_state, x, context.get_time(), status)
        elif j >= deadline:  # the outstanding request is too old
            x[self._DEADLINE] = math.inf
            x[self._TRIGGER] = math.inf  # no further request: hold (see module doc)
            status[_POLICY_TIMEOUT] = 1.0

    def _update_trigger(self, x, status, s_from: float | None = None) -> None:
        """Set the plan index from which the next request goes out
        (``chunk_plan.trigger_index``), or +inf while a request is
        outstanding; ``s_from``: the new chunk's demonstration start."""
        meta = x[:self._M]
        # A request outstanding, or timed out:
        if meta[self._ANSWERED] < status[_REQUEST_ID] - 0.5 or status[_POLICY_TIMEOUT] > 0.5:
            meta[self._TRIGGER] = math.inf
            return
        meta[self._TRIGGER] = trigger_index(int(meta[self._LAST]), x[self._s0:self._q0], self.period, self._inv_h,
                                            self.trigger_remaining, self.mode, self.execute_demo, s_from)

    def _request(self, discrete_state, x, t, status):
        meta, plan_s, plan_q = self._views(x)
        h = self.period
        t0, last = float(meta[self._T0]), int(meta[self._LAST])
        js, t_start = request_tick(self.mode, t, t0, h, self.predicted_latency)
        row = min(js, last)
        status[_REQUEST_ID] += 1.0
        req = discrete_state.get_mutable_value(self._req)
        req[RequestLayout.REQUEST_ID] = status[_REQUEST_ID]
        req[RequestLayout.T_REQUEST] = t
        req[RequestLayout.T_START] = t_start
        req[RequestLayout.S_START] = plan_s[row]
        req[RequestLayout.Q_START:] = plan_q[row]
        meta[self._TRIGGER] = math.inf  # outstanding until a chunk answers it
        if self.deadline < math.inf:  # plan index of the tick at which it times out
            meta[self._DEADLINE] = deadline_index(t, t0, h, self.deadline)

    def _receive(self, context, discrete_state, x, status, t):
        new_id = int(self._chunk_id.Eval(context)[0] + 0.5)
        meta = x[:self._M]
        t_next = t + self.period
        tc = self._timed.Eval(context)
        meta[self._SEEN] = new_id
        record = {"chunk_id": new_id, "t_received": t}
        if tc is not None:
            meta[self._ANSWERED] = max(meta[self._ANSWERED], tc.chunk.request_id)
            if meta[self._ANSWERED] >= status[_REQUEST_ID] - 0.5:
                meta[self._DEADLINE] = math.inf  # the outstanding request is answered
            record.update(request_id=tc.chunk.request_id, t_request=tc.chunk.t_request,
                          t_answer=tc.chunk.t_answer, t_start=tc.chunk.t_start, timed_chunk=tc)
        try:
            if tc is None:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent none")
            if tc.chunk_id != new_id:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent chunk {tc.chunk_id}")
            if status[_POLICY_TIMEOUT] > 0.5:
                raise InvalidChunkError(f"chunk {new_id} came after the policy deadline "
                                        f"({self.deadline} s) had passed: holding")
            self.validate(tc)
            record.update(self._splice(x, tc, t_next))
            status[_ACTIVE_CHUNK_ID] = new_id
            status[_N_SPLICES] += 1.0
            status[_LAST_SPLICE_LATE] = record["late"]
            status[_LAST_SPLICE_JUMP] = record["jump"]
            record["rejected"] = ""
        except InvalidChunkError as e:
            record["rejected"] = str(e)
            status[_N_REJECTED] += 1.0
            self._update_trigger(x, status)
            self._log_list(context).append(record)
            if self.on_invalid_chunk == "raise":
                raise
            return
        self._update_trigger(x, status, tc.chunk.s_start)
        self._log_list(context).append(record)

    def _splice(self, x, tc: TimedChunk, t_next: float) -> dict:
        meta, plan_s, plan_q = self._views(x)
        total, record = splice(plan_s, plan_q, float(meta[self._T0]), int(meta[self._LAST]), t_next, self.period,
                               self.capacity, self.mode, self.execute_demo, self.position_limits, tc)
        meta[self._T0] = t_next
        meta[self._LAST] = total - 1
        meta[self._NEXT] = -1.0  # this tick's update is for t_next, plan row 0
        return record
