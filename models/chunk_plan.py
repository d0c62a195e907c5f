"""The client's plan arithmetic: checking a chunk, splicing it into the plan,
and the plan index at which the next request goes out.

The plan is a time-stamped sequence resampled onto the servo grid: row ``j``
is the tick ``t0 + j h``; ``plan_s`` holds each row's demonstration time and
``plan_q`` (rows, n) its joint positions; ``last`` is the plan's last row,
the rows after it repeat it (padding, so a horizon is one contiguous slice).
``rtvla.systems.client.chunk_executor.ChunkExecutor`` holds the plan and
calls these once per chunk.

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

Resampling is linear between waypoints (a first-order hold, as the retimer's
durations define it); the plan ends on the chunk's last waypoint exactly,
and is held there once it runs out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.arguments import nonnegative_finite, one_of, positive_finite, whole_number
from rtvla.models.retiming.resample import linear_resample as resample  # the retimer's own interpolation

EPS = 1e-9  # tolerance on floating-point times, far below any servo period

MODES = ("rtc", "naive", "sync")
ON_INVALID_CHUNK = ("reject", "raise")  # keep the plan and record the rejection, or stop the run
# A waypoint this far outside the joint range (rad) rejects its chunk; closer,
# it is clipped into the range at the splice (a policy's small overshoot at a
# joint's end stop is not garbage).
LIMIT_TOLERANCE = 0.05


# The plan's metadata, the head of the executor's plan array: t0 = time of
# plan row 0; last = index of the plan's last sample; seen = id of the newest
# chunk received; trigger = plan index from which the next request goes out
# (+inf while one is outstanding); answered = newest request id answered;
# next = plan index of the tick after the last update's (the update at the
# tick t_k = t0 + (j - 1) h has next = j; a splice rebases it to 0), counted
# rather than recomputed from the clock on every tick; deadline = plan index
# at which the outstanding request times out (+inf when none is outstanding);
# pause = plan index at which it pauses the plan (+inf: none, or the pause is
# off; ``rtvla.models.chunk_pause``); t_active = the executing chunk's start;
# accept = the lowest request id whose answer may be spliced (a pause
# supersedes the requests before it).
PLAN_META = ("t0", "last", "seen", "trigger", "answered", "next", "deadline", "pause", "t_active", "accept")
T0, LAST, SEEN, TRIGGER, ANSWERED, NEXT, DEADLINE, PAUSE, T_ACTIVE, ACCEPT = range(len(PLAN_META))


def initial_meta() -> np.ndarray:
    """The metadata of a one-sample plan at rest: nothing outstanding (trigger
    row 0: the plan has run out), the first update (at t0) for plan row 1."""
    return np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, math.inf, -math.inf, 0.0])


class InvalidChunkError(ValueError):
    """A chunk the executor cannot run."""


@dataclass(frozen=True)
class PlanSettings:
    """The executor's arguments, checked.

    Attributes:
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

    num_joints: int
    period: float
    horizon: int
    capacity: int
    trigger_remaining: float
    predicted_latency: float
    initial_q: np.ndarray
    on_invalid_chunk: str
    execute_demo: float
    mode: str
    deadline: float
    position_limits: tuple | None


def plan_settings(num_joints, period, horizon, capacity, trigger_remaining, predicted_latency, initial_q,
                  on_invalid_chunk="reject", execute_demo=0.0, mode="rtc", deadline=math.inf,
                  position_limits=None) -> PlanSettings:
    """``PlanSettings``, or a ValueError naming the argument (as ``ChunkExecutor: <name>``)."""
    n = whole_number(num_joints, "ChunkExecutor: num_joints", 1)
    horizon = whole_number(horizon, "ChunkExecutor: horizon N", 1)
    capacity = whole_number(capacity, "ChunkExecutor: capacity", 2, "ticks")
    period = positive_finite(period, "ChunkExecutor: period")
    trigger_remaining = nonnegative_finite(trigger_remaining, "ChunkExecutor: trigger_remaining")
    predicted_latency = nonnegative_finite(predicted_latency, "ChunkExecutor: predicted_latency")
    one_of(on_invalid_chunk, "ChunkExecutor: on_invalid_chunk", ON_INVALID_CHUNK)
    q0 = np.asarray(initial_q, dtype=float)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"ChunkExecutor: initial_q must be {n} finite values, got {initial_q!r}")
    execute_demo = nonnegative_finite(execute_demo, "ChunkExecutor: execute_demo")
    one_of(mode, "ChunkExecutor: mode", MODES)
    if math.isnan(deadline) or deadline <= 0:
        raise ValueError(f"ChunkExecutor: deadline must be a number > 0 s (inf = none), got {deadline!r}")
    limits = None
    if position_limits is not None:
        lo, hi = (np.asarray(v, dtype=float) for v in position_limits)
        if lo.shape != (n,) or hi.shape != (n,) or not np.all(lo <= hi):
            raise ValueError(f"ChunkExecutor: position_limits must be (lower, upper) of {n} values each "
                             f"with lower <= upper, got {position_limits!r}")
        if np.any(q0 < lo) or np.any(q0 > hi):
            raise ValueError(f"ChunkExecutor: initial_q {q0.tolist()} is outside position_limits")
        limits = (lo, hi)
    return PlanSettings(n, float(period), int(horizon), int(capacity), float(trigger_remaining),
                        float(predicted_latency), q0.copy(), on_invalid_chunk, float(execute_demo), mode,
                        float(deadline), limits)


def check_chunk(chunk_id, waypoints: np.ndarray, step_durations: np.ndarray, t_start: float,
                num_joints: int, horizon: int = 0, position_limits=None, t_request: float = -math.inf,
                t_active: float = -math.inf) -> None:
    """Raise ``InvalidChunkError`` saying what is wrong with the chunk, if anything:
    its shape (``horizon`` > 0: exactly H waypoints), a non-finite waypoint or
    duration, a waypoint outside ``position_limits`` by more than
    ``LIMIT_TOLERANCE`` (less is clipped at the splice), or time going
    backwards: a start before its request (``t_request``) or before the start
    of the chunk executing (``t_active``)."""
    w, cid = waypoints, chunk_id
    if w.ndim != 2 or w.shape[1] != num_joints or w.shape[0] < 2 or (horizon and w.shape[0] != horizon):
        want = f"H = {horizon}" if horizon else "H >= 2"
        raise InvalidChunkError(f"chunk {cid}: wrong shape: waypoints must be ({want}, n = {num_joints}), "
                                f"got {w.shape}")
    # Once per chunk: ``.all()`` of the test is cheaper than ``np.any`` of
    # its negation; the entry at fault is looked for only if there is one.
    if not np.isfinite(w).all():
        i, j = (int(x) for x in np.argwhere(~np.isfinite(w))[0])
        raise InvalidChunkError(f"chunk {cid}: waypoints[{i}, {j}] is {float(w[i, j])!r}, not a finite position")
    dt = step_durations
    if dt.shape != (w.shape[0] - 1,):
        raise InvalidChunkError(f"chunk {cid}: step_durations must have H-1 = {w.shape[0] - 1} entries, got {dt.shape}")
    ok = np.isfinite(dt) & (dt > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise InvalidChunkError(f"chunk {cid}: step_durations[{i}] is {float(dt[i])!r}, not a finite duration > 0 s")
    if not math.isfinite(t_start):
        raise InvalidChunkError(f"chunk {cid}: t_start is {t_start!r}")
    if t_start < t_request - EPS or t_start < t_active - EPS:
        before = "its request" if t_start < t_request - EPS else "the chunk executing"
        raise InvalidChunkError(f"chunk {cid}: time going backwards: it starts at t = {t_start:.4f} s, before "
                                f"{before} (t = {max(t_request, t_active):.4f} s)")
    if position_limits is not None:
        lo, hi = position_limits
        out = (w < lo - LIMIT_TOLERANCE) | (w > hi + LIMIT_TOLERANCE)
        if out.any():
            i, j = (int(x) for x in np.argwhere(out)[0])
            raise InvalidChunkError(f"chunk {cid}: waypoints[{i}, {j}] = {float(w[i, j]):.4f} rad is outside the "
                                    f"joint range [{float(lo[j]):.4f}, {float(hi[j]):.4f}] by more than "
                                    f"{LIMIT_TOLERANCE} rad")


def trigger_index(last: int, plan_s: np.ndarray, period: float, inv_period: float, trigger_remaining: float,
                  mode: str, execute_demo: float, s_from: float | None = None) -> int:
    """The plan index from which the next request goes out: the first k with
    ``plan_remaining = (last - k) h <= trigger_remaining`` (``sync``: the
    plan's end). ``plan_remaining`` only falls as the plan runs, so testing
    the index is the same as testing it. With ``execute_demo`` and a new
    chunk starting at demonstration time ``s_from``, the first plan index
    whose demonstration time reaches ``s_from + execute_demo`` if that comes
    earlier."""
    if mode == "sync":  # ask once the plan has run out (execute_demo cut it at the splice)
        return last
    limit, h = trigger_remaining + EPS, period

    def low_enough(k):  # the product the status reports, compared as the executor's tick does
        return (last - k) * h <= limit

    k = min(last, max(0, last - int(limit * inv_period)))  # within a step of the answer
    while k > 0 and low_enough(k - 1):
        k -= 1
    while not low_enough(k):
        k += 1
    if execute_demo > 0 and s_from is not None:
        k = min(k, int(np.searchsorted(plan_s[:last + 1], s_from + execute_demo - EPS)))
    return k


def request_tick(mode: str, t: float, t0: float, period: float, predicted_latency: float) -> tuple[int, float]:
    """(plan index, time) of the tick a request made at ``t`` asks the chunk
    to start at: ``rtc``, where the plan will be when the chunk is predicted
    to start; ``naive`` / ``sync``, the tick after this update (where it is now)."""
    h = period
    if mode == "rtc":
        js = int(math.ceil((t + predicted_latency - t0) / h - EPS))
    else:
        js = int(round((t - t0) / h)) + 1
    return js, t0 + js * h


def deadline_index(t: float, t0: float, period: float, deadline: float) -> int:
    """Plan index at which a request made at ``t`` times out: that of the
    first update at or after ``t + deadline`` (the executor's tick compares
    the plan index of the tick after its update)."""
    h = period
    return int(round((t - t0) / h)) + 1 + int(math.ceil(deadline / h - EPS))


def _execution_horizon(times, values, demo_times, execute_demo):
    """``sync`` with an execution horizon: the chunk cut where its
    demonstration time reaches ``demo_times[0] + execute_demo``."""
    s_end = demo_times[0] + execute_demo
    if s_end >= demo_times[-1]:
        return times, values
    t_end = float(np.interp(s_end, demo_times, times))
    upto = int(np.searchsorted(times, t_end, side="left"))  # times[upto - 1] < t_end
    end = resample(times, values, np.array([t_end]))
    return np.append(times[:upto], t_end), np.vstack([values[:upto], end])


def splice(plan_s: np.ndarray, plan_q: np.ndarray, t0: float, last: int, t_next: float, period: float,
           capacity: int, mode: str, execute_demo: float, position_limits, tc,
           resume: bool = False) -> tuple[int, dict]:
    """Splice the timed chunk ``tc`` into the plan (in place) for the tick
    ``t_next``; the plan's row 0 becomes ``t_next``. Returns the new plan's
    length and the splice's record (``t_splice``, ``late``, ``jump``,
    ``n_samples``, ``n_clipped``); an ``InvalidChunkError`` (plan untouched)
    if it does not fit in ``capacity`` rows. ``resume`` (after a pause,
    ``rtvla.models.chunk_pause``): a late chunk starts from its first
    waypoint, where the paused plan rests, instead of skipping its past."""
    h = period
    j = int(round((t_next - t0) / h))  # the first tick still to run
    times = tc.times
    if mode == "rtc":
        k = int(math.ceil((tc.chunk.t_start - t0) / h - EPS))  # the tick the chunk starts at
        late = max(0.0, (j - k) * h)
        if late > 0 and resume:
            # A pause rests where the chunk starts: skipping the chunk's past would jump.
            times = times + (j - k) * h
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
    if mode == "sync" and execute_demo > 0:
        # Execute only the execution horizon of the chunk, then ask again.
        times, values = _execution_horizon(times, values, tc.demo_times, execute_demo)
    m = max(1, int(math.ceil((times[-1] - grid0) / h - EPS)) + 1)
    total = keep.size + m
    if total > capacity:
        raise InvalidChunkError(
            f"chunk {tc.chunk_id}: needs {total} ticks of plan buffer, capacity is {capacity} "
            f"(raise executor capacity)")
    new = resample(times, values, grid0 + h * np.arange(m))
    n_clipped = 0
    if position_limits is not None:
        lo, hi = position_limits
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
    jump = float(np.abs(new[0, 1:] - old_at_splice).max())
    return total, {"t_splice": grid0, "late": late, "jump": jump, "n_samples": m, "n_clipped": n_clipped}
