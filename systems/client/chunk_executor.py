"""ChunkExecutor: the client's plan -- splices chunks in and feeds the controller.

Client side. It holds the current time-stamped plan, already resampled onto
the servo grid, and every servo tick:

1. if the server has published a new chunk, fetches the ``TimedChunk``,
   validates it and splices it into the plan (where: see the modes below);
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

Modes (paper, sections 1 and 3.1; Black et al., real-time chunking):

- ``rtc`` (real-time-chunking-consistent, the method): the request says when
  the new chunk is predicted to start, ``t_request + predicted_latency``
  rounded up onto the servo grid, and where the plan will be then; the
  prefix that runs while the policy thinks is frozen, the policy continues
  it from its end, and the chunk is spliced in at exactly that tick (if it
  arrives later, at the next tick, skipping the part already in the past).
- ``naive`` (naive asynchronous, a baseline): the request carries the plan
  at the tick after the request (the state the policy is asked to act
  from); when the chunk arrives it replaces the plan at the next tick,
  starting from its first waypoint. The plan moved on while the policy
  thought, so each splice jumps back by what ran meanwhile.
- ``sync`` (synchronous, a baseline): the executor asks only once the plan
  has run out, holds position while the policy thinks, and starts the chunk
  from its first waypoint when it arrives; with ``execute_demo`` > 0 only
  that much demonstration time of each chunk is executed before the next
  request (the execution horizon), the rest is dropped.

A chunk with a non-finite waypoint or duration, the wrong shape, or one too
long for the plan buffer is rejected with a clear message: with
``on_invalid_chunk="reject"`` (default) the plan already executing is not
touched, the rejection is counted in ``status`` and recorded in the splice
log (``splice_log(context)``) and the next request goes out; with ``"raise"``
the simulation stops with an ``InvalidChunkError``.

Resampling is linear between waypoints (a first-order hold, as the retimer's
durations define it); the plan ends on the chunk's last waypoint exactly,
and is held there once it runs out.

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

Args:
    num_joints: n.
    period: servo period h (s).
    horizon: N, the controller's horizon in ticks (>= 1).
    capacity: plan buffer length in ticks (must hold the longest chunk plus
        the prefix still to run when it arrives).
    trigger_remaining: request a new chunk when at most this much plan is left (s).
    execute_demo: also request one once the plan has run this much
        demonstration time (s) into the newest chunk (0 = off): real-time
        chunking's execution horizon, so the tail of a chunk is replaced
        before it runs, however fast the chunk is played.
    predicted_latency: the executor's estimate of request-to-chunk time (s).
    initial_q: where the arm rests at t = 0 (rad).
    on_invalid_chunk: ``"reject"`` or ``"raise"``.
    mode: ``"rtc"`` (default), ``"naive"`` or ``"sync"`` (see above).
    deadline: seconds a request may stay unanswered before the policy is
        declared timed out (``math.inf`` = never).
    position_limits: ``(lower, upper)`` joint limits (rad, n each) into
        which every chunk's waypoints are clipped (the count is recorded in
        the splice log as ``n_clipped``), or None (no clipping).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rtvla.models.arguments import whole_number
from rtvla.models.retiming.resample import linear_resample as resample  # the retimer's own interpolation
from rtvla.systems.messages import RequestLayout, TimedChunk

_EPS = 1e-9


MODES = ("rtc", "naive", "sync")


class InvalidChunkError(ValueError):
    """A chunk the executor cannot run."""


class ChunkExecutor(LeafSystem):
    # status = STATUS_FIELDS, then r_0 (n): the reference for the next tick,
    # repeated from ``reference`` so a log needs no extra system to pick it.
    STATUS_FIELDS = ("active_chunk_id", "plan_remaining", "s", "holding", "n_splices",
                     "n_rejected", "request_id", "last_splice_late", "last_splice_jump", "policy_timeout")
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
        n = self.num_joints = whole_number(num_joints, "ChunkExecutor: num_joints", 1)
        horizon = whole_number(horizon, "ChunkExecutor: horizon N", 1)
        capacity = whole_number(capacity, "ChunkExecutor: capacity", 2, "ticks")
        for name, v in (("period", period), ("trigger_remaining", trigger_remaining),
                        ("predicted_latency", predicted_latency)):
            if not (math.isfinite(v) and v >= 0) or (name == "period" and v <= 0):
                raise ValueError(f"ChunkExecutor: {name} must be a finite number "
                                 f"{'> 0' if name == 'period' else '>= 0'} s, got {v!r}")
        if on_invalid_chunk not in ("reject", "raise"):
            raise ValueError(f"ChunkExecutor: on_invalid_chunk must be 'reject' or 'raise', got {on_invalid_chunk!r}")
        q0 = np.asarray(initial_q, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"ChunkExecutor: initial_q must be {n} finite values, got {initial_q!r}")
        self.period = h = float(period)
        self.horizon = int(horizon)
        self.capacity = int(capacity)
        self.trigger_remaining = float(trigger_remaining)
        if not (math.isfinite(execute_demo) and execute_demo >= 0):
            raise ValueError(f"ChunkExecutor: execute_demo must be a finite number >= 0 s, got {execute_demo!r}")
        self.execute_demo = float(execute_demo)
        self.predicted_latency = float(predicted_latency)
        self.on_invalid_chunk = on_invalid_chunk
        if mode not in MODES:
            raise ValueError(f"ChunkExecutor: mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        if math.isnan(deadline) or deadline <= 0:
            raise ValueError(f"ChunkExecutor: deadline must be a number > 0 s (inf = none), got {deadline!r}")
        self.deadline = float(deadline)
        self.position_limits = None
        if position_limits is not None:
            lo, hi = (np.asarray(v, dtype=float) for v in position_limits)
            if lo.shape != (n,) or hi.shape != (n,) or not np.all(lo <= hi):
                raise ValueError(f"ChunkExecutor: position_limits must be (lower, upper) of {n} values each "
                                 f"with lower <= upper, got {position_limits!r}")
            if np.any(q0 < lo) or np.any(q0 > hi):
                raise ValueError(f"ChunkExecutor: initial_q {q0.tolist()} is outside position_limits")
            self.position_limits = (lo, hi)
        self.initial_q = q0.copy()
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
        # held as abstract state and updated *in place* by the tick. Why not a
        # discrete state group: Drake copies a leaf's whole discrete state into
        # and out of every discrete update, and the plan (~5k values) made
        # those copies ~20% of the LagPlant loop's instructions (callgrind;
        # ~6% of its wall time, memcpy being cheap per instruction). In place
        # is safe here: nothing else reads the plan (no output or cache entry
        # depends on it, the outputs are the small groups below), updates are
        # never rolled back in a discrete-only loop, and every context has its
        # own array (a Context clone deep-copies it). One array, so the hot
        # path pays per pybind call (~1.5 us each here), not per byte.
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
        status[self.STATUS_FIELDS.index("holding")] = 1.0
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

    # ------------------------------------------------------------ validation
    def validate(self, tc: TimedChunk) -> None:
        """Raise ``InvalidChunkError`` saying what is wrong with ``tc``, if anything."""
        if not isinstance(tc, TimedChunk):
            raise InvalidChunkError(f"expected a TimedChunk, got {type(tc).__name__}")
        w = tc.chunk.waypoints
        cid = tc.chunk_id
        if w.ndim != 2 or w.shape[1] != self.num_joints or w.shape[0] < 2:
            raise InvalidChunkError(f"chunk {cid}: waypoints must be (H >= 2, n = {self.num_joints}), got {w.shape}")
        # Once per chunk: ``.all()`` of the test is cheaper than ``np.any`` of
        # its negation; the entry at fault is looked for only if there is one.
        if not np.isfinite(w).all():
            i, j = (int(x) for x in np.argwhere(~np.isfinite(w))[0])
            raise InvalidChunkError(f"chunk {cid}: waypoints[{i}, {j}] is {float(w[i, j])!r}, not a finite position")
        dt = tc.step_durations
        if dt.shape != (w.shape[0] - 1,):
            raise InvalidChunkError(f"chunk {cid}: step_durations must have H-1 = {w.shape[0] - 1} entries, got {dt.shape}")
        ok = np.isfinite(dt) & (dt > 0)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise InvalidChunkError(f"chunk {cid}: step_durations[{i}] is {float(dt[i])!r}, not a finite duration > 0 s")
        if not math.isfinite(tc.chunk.t_start):
            raise InvalidChunkError(f"chunk {cid}: t_start is {tc.chunk.t_start!r}")

    # ------------------------------------------------------------------ tick
    def _tick(self, context, discrete_state):
        # Hot path (every servo tick). Each pybind call costs ~2-3 us here and
        # each numpy slice ~1 us (a scalar ~0.1-0.2 us), so the common case is
        # four pybind calls, two slice copies and a few scalars: the horizon
        # is one contiguous slice (the plan is padded), the metadata is read
        # in one go, the plan index is counted (the clock is read only when a
        # chunk arrives or a request goes out), the constants come from one
        # tuple, and the tick at which the next request goes out is found once
        # per chunk (``_update_trigger``) rather than tested every tick.
        x = context.get_abstract_state(self._plan).get_value()  # updated in place, see __init__
        # A chunk only comes in answer to a request, so the notification is
        # read only while one is outstanding (trigger = +inf; also after a
        # timeout, to reject late answers): an input Eval is ~10k instructions.
        if x.item(3) == math.inf and self._chunk_id.Eval(context).item(0) > x.item(2) + 0.5:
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
        status[1] = (last - k) * h  # plan_remaining
        status[2] = x[s0 + k]  # s
        status[3] = 1.0 if j >= last else 0.0  # holding
        status[self._NS:] = ref[:n]  # r_0
        if j >= trigger:  # nothing outstanding and the plan is running out
            self._request(discrete_state, x, context.get_time(), status)
        elif j >= deadline:  # the outstanding request is too old
            x[self._DEADLINE] = math.inf
            x[self._TRIGGER] = math.inf  # no further request: hold (see module doc)
            status[9] = 1.0  # policy_timeout

    def _update_trigger(self, x, status, s_from: float | None = None) -> None:
        """Set the plan index from which the next request goes out: the first
        k with ``plan_remaining = (last - k) h <= trigger_remaining``, or
        +inf while a request is outstanding. ``plan_remaining`` only falls as
        the plan runs, so testing the index is the same as testing it. With
        ``execute_demo`` and a new chunk starting at demonstration time
        ``s_from``, the first plan index whose demonstration time reaches
        ``s_from + execute_demo`` if that comes earlier."""
        meta = x[:self._M]
        if meta[self._ANSWERED] < status[6] - 0.5 or status[9] > 0.5:  # outstanding, or timed out
            meta[self._TRIGGER] = math.inf
            return
        last = int(meta[self._LAST])
        if self.mode == "sync":  # ask once the plan has run out (execute_demo cut it at the splice)
            meta[self._TRIGGER] = last
            return
        limit, h = self.trigger_remaining + _EPS, self.period

        def low_enough(k):  # the product the status reports, compared as _tick did
            return (last - k) * h <= limit

        k = min(last, max(0, last - int(limit * self._inv_h)))  # within a step of the answer
        while k > 0 and low_enough(k - 1):
            k -= 1
        while not low_enough(k):
            k += 1
        if self.execute_demo > 0 and s_from is not None:
            plan_s = x[self._s0:self._s0 + last + 1]
            k = min(k, int(np.searchsorted(plan_s, s_from + self.execute_demo - _EPS)))
        meta[self._TRIGGER] = k

    def _request(self, discrete_state, x, t, status):
        meta, plan_s, plan_q = self._views(x)
        h = self.period
        t0, last = float(meta[self._T0]), int(meta[self._LAST])
        if self.mode == "rtc":  # where the plan will be when the chunk is predicted to start
            js = int(math.ceil((t + self.predicted_latency - t0) / h - _EPS))
        else:  # where it is now: the tick after this update (naive; sync: the plan's end)
            js = int(round((t - t0) / h)) + 1
        t_start = t0 + js * h
        row = min(js, last)
        status[6] += 1.0
        req = discrete_state.get_mutable_value(self._req)
        req[RequestLayout.REQUEST_ID] = status[6]
        req[RequestLayout.T_REQUEST] = t
        req[RequestLayout.T_START] = t_start
        req[RequestLayout.S_START] = plan_s[row]
        req[RequestLayout.Q_START:] = plan_q[row]
        meta[self._TRIGGER] = math.inf  # outstanding until a chunk answers it
        if self.deadline < math.inf:  # plan index of the tick at which it times out
            # The first update at or after t + deadline; _tick compares the
            # plan index of the tick after its update.
            meta[self._DEADLINE] = int(round((t - t0) / h)) + 1 + int(math.ceil(self.deadline / h - _EPS))

    def _receive(self, context, discrete_state, x, status, t):
        new_id = int(self._chunk_id.Eval(context)[0] + 0.5)
        meta = x[:self._M]
        t_next = t + self.period
        tc = self._timed.Eval(context)
        meta[self._SEEN] = new_id
        record = {"chunk_id": new_id, "t_received": t}
        if tc is not None:
            meta[self._ANSWERED] = max(meta[self._ANSWERED], tc.chunk.request_id)
            if meta[self._ANSWERED] >= status[6] - 0.5:
                meta[self._DEADLINE] = math.inf  # the outstanding request is answered
            record.update(request_id=tc.chunk.request_id, t_request=tc.chunk.t_request,
                          t_answer=tc.chunk.t_answer, t_start=tc.chunk.t_start, timed_chunk=tc)
        try:
            if tc is None:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent none")
            if tc.chunk_id != new_id:
                raise InvalidChunkError(f"the server announced chunk {new_id} but sent chunk {tc.chunk_id}")
            if status[9] > 0.5:
                raise InvalidChunkError(f"chunk {new_id} came after the policy deadline "
                                        f"({self.deadline} s) had passed: holding")
            self.validate(tc)
            record.update(self._splice(x, tc, t_next))
            status[0] = new_id
            status[4] += 1.0
            status[7] = record["late"]
            status[8] = record["jump"]
            record["rejected"] = ""
        except InvalidChunkError as e:
            record["rejected"] = str(e)
            status[5] += 1.0
            self._update_trigger(x, status)
            self._log_list(context).append(record)
            if self.on_invalid_chunk == "raise":
                raise
            return
        self._update_trigger(x, status, tc.chunk.s_start)
        self._log_list(context).append(record)

    def _splice(self, x, tc: TimedChunk, t_next: float) -> dict:
        h, cap = self.period, self.capacity
        meta, plan_s, plan_q = self._views(x)
        t0, last = float(meta[self._T0]), int(meta[self._LAST])
        j = int(round((t_next - t0) / h))  # the first tick still to run
        times = tc.times
        if self.mode == "rtc":
            k = int(math.ceil((tc.chunk.t_start - t0) / h - _EPS))  # the tick the chunk starts at
            late = max(0.0, (j - k) * h)
            k = max(k, j)
        else:  # naive / sync: the chunk starts at the next tick, from its first waypoint
            k, late = j, 0.0
            times = times - times[0] + (t0 + j * h)
        # Old plan from the next tick up to the splice, held at its end if it ran out.
        keep = np.minimum(np.arange(j, k), last)
        keep_s, keep_q = plan_s.take(keep), plan_q.take(keep, axis=0)
        old_at_splice = plan_q[min(k, last)].copy()  # the plan is overwritten below
        grid0 = t0 + k * h
        w = tc.chunk.waypoints
        values = np.empty((w.shape[0], w.shape[1] + 1))  # [demo time | q], as np.column_stack, cheaper
        values[:, 0] = tc.demo_times
        values[:, 1:] = w
        if self.mode == "sync" and self.execute_demo > 0:
            # Execute only the execution horizon of the chunk, then ask again.
            s_end = tc.demo_times[0] + self.execute_demo
            if s_end < tc.demo_times[-1]:
                t_end = float(np.interp(s_end, tc.demo_times, times))
                upto = int(np.searchsorted(times, t_end, side="left"))  # times[upto - 1] < t_end
                end = resample(times, values, np.array([t_end]))
                times, values = np.append(times[:upto], t_end), np.vstack([values[:upto], end])
        m = max(1, int(math.ceil((times[-1] - grid0) / h - _EPS)) + 1)
        total = keep.size + m
        if total > cap:
            raise InvalidChunkError(
                f"chunk {tc.chunk_id}: needs {total} ticks of plan buffer, capacity is {cap} "
                f"(raise executor capacity)")
        new = resample(times, values, grid0 + h * np.arange(m))
        n_clipped = 0
        if self.position_limits is not None:
            lo, hi = self.position_limits
            outside = (new[:, 1:] < lo) | (new[:, 1:] > hi)
            n_clipped = int(np.count_nonzero(outside))
            if n_clipped:
                new[:, 1:] = np.clip(new[:, 1:], lo, hi)
        plan_s[:keep.size] = keep_s
        plan_q[:keep.size] = keep_q
        plan_s[keep.size:total] = new[:, 0]
        plan_q[keep.size:total] = new[:, 1:]
        plan_s[total:] = new[-1, 0]  # padding: the horizon past the end holds the last sample
        plan_q[total:] = new[-1, 1:]
        meta[self._T0] = t_next
        meta[self._LAST] = total - 1
        meta[self._NEXT] = -1.0  # this tick's update is for t_next, plan row 0
        jump = float(np.abs(new[0, 1:] - old_at_splice).max())
        return {"t_splice": grid0, "late": late, "jump": jump, "n_samples": m, "n_clipped": n_clipped}
