"""The executor's pause: when no chunk comes, bring the plan to rest along its own path.

When no fresh chunk has arrived ``pause_after`` seconds past the tick one was
due and the plan is running out, the executor pauses (the authors' client
pauses the arm when its server is silent for 0.2 s): it rewrites the rest of
its plan so that the reference slows down along the same path and stops,
with no jump and, where the plan leaves room, within the acceleration limit;
then it asks again from that rest point, and resumes with the first chunk
that answers a request made in the pause, from the chunk's first waypoint
(``rtvla.models.chunk_plan.splice``, ``resume``). Plan layout: as in
``rtvla.models.chunk_plan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.chunk_plan import ACCEPT, ANSWERED, DEADLINE, LAST, PAUSE, T0

EPS = 1e-9


def pause_index(due: int, last: int, period: float, pause_after: float, trigger_remaining: float) -> int:
    """The plan index at which an unanswered request pauses the plan: once
    ``pause_after`` has passed since the chunk was due (plan index ``due``)
    and no more than ``trigger_remaining`` of plan is left."""
    h = period
    return max(due + int(math.ceil(pause_after / h - EPS)), last - int(trigger_remaining / h + EPS))


def brake_ticks(path_q: np.ndarray, period: float, acceleration) -> int:
    """Ticks K in which the reference, running one plan row per tick along
    ``path_q`` (rows, n), can slow to rest with its speed falling by 1/K rows
    per tick within ``acceleration`` (rad/s^2 per joint), and still stop
    on the path (it covers (K - 1) / 2 rows): K = 1 is an immediate stop."""
    rows = path_q.shape[0] - 1  # the rows still ahead of the current one
    if rows <= 0:
        return 1
    step = np.abs(np.diff(path_q, axis=0)).max(axis=0)  # the largest row step of each joint (rad)
    a = np.asarray(acceleration, dtype=float)
    # Speed falling by 1/K rows per tick changes joint velocity by step / (K h) per tick.
    moving = step > 0
    need = int(math.ceil(float((step[moving] / (a[moving] * period ** 2)).max()) - EPS)) if moving.any() else 1
    return max(1, min(need, 2 * rows + 1))


def brake(plan_s: np.ndarray, plan_q: np.ndarray, j: int, last: int, period: float, acceleration,
          max_last: int | None = None) -> int:
    """Rewrite the plan (in place) from row ``j`` (the next tick's) so that it
    comes to rest along rows ``j - 1 .. last``; returns the new last row
    (at most ``max_last``, the plan buffer's: braking harder if it must).
    Rows after it repeat it (the padding). A plan already at its end is left."""
    if j >= last:
        return last
    start = max(j - 1, 0)
    path_q, path_s = plan_q[start:last + 1].copy(), plan_s[start:last + 1].copy()
    K = brake_ticks(path_q, period, acceleration)
    if max_last is not None:
        K = max(1, min(K, max_last - j + 1))
    speed = 1.0 - np.arange(1, K + 1) / K  # rows per tick, after each tick's decrement
    sigma = np.cumsum(speed)  # fractional rows past ``start``, ending at (K - 1) / 2
    sigma = np.minimum(sigma, path_q.shape[0] - 1)
    rows = np.arange(path_q.shape[0])
    new_last = j + K - 1
    plan_q[j:new_last + 1] = np.column_stack([np.interp(sigma, rows, path_q[:, i]) for i in range(path_q.shape[1])])
    plan_s[j:new_last + 1] = np.interp(sigma, rows, path_s)
    plan_q[new_last + 1:] = plan_q[new_last]
    plan_s[new_last + 1:] = plan_s[new_last]
    return new_last


def begin_pause(meta, plan_s, plan_q, j: int, period: float, acceleration, request_id: int,
                max_last: int | None = None) -> None:
    """The pause begins at plan row ``j``: brake the plan (``meta`` is the
    plan's metadata, ``rtvla.models.chunk_plan.PLAN_META``) and supersede the
    requests up to ``request_id``."""
    meta[LAST] = brake(plan_s, plan_q, j, int(meta[LAST]), period, acceleration, max_last)
    meta[ACCEPT] = request_id + 1.0


def rest_request(meta, plan_s, plan_q, j: int, period: float, pause_after: float) -> tuple:
    """(t_start, s_start, q_start) of the request a pause sends at plan row
    ``j``: from where the braked plan rests; the next one goes out ``pause_after`` later."""
    last = int(meta[LAST])
    meta[PAUSE] = j + int(math.ceil(pause_after / period - EPS))
    return float(meta[T0]) + max(last, j) * period, plan_s[last], plan_q[last]


def resume(meta, request_id: int) -> None:
    """A chunk answered the pause: every request up to ``request_id`` is answered or superseded."""
    meta[ACCEPT] = request_id + 1.0
    meta[ANSWERED] = request_id
    meta[DEADLINE] = meta[PAUSE] = math.inf


@dataclass(frozen=True)
class PauseSettings:
    """The executor's pause (module docstring), checked.

    Attributes:
        pause_after: seconds past the tick a chunk was due before pausing (0 = never:
            the plan runs out and holds its last sample, as without faults).
        acceleration: per-joint acceleration limit of the braking (rad/s^2, n).
    """

    pause_after: float = 0.0
    acceleration: tuple = ()

    def __post_init__(self):
        if not (math.isfinite(self.pause_after) and self.pause_after >= 0):
            raise ValueError(f"ChunkExecutor: pause_after must be a finite number >= 0 s, got {self.pause_after!r}")
        a = np.asarray(self.acceleration, dtype=float)
        if self.pause_after > 0 and (a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a) & (a > 0))):
            raise ValueError(f"ChunkExecutor: the pause's acceleration must be finite numbers > 0 rad/s^2, "
                             f"got {self.acceleration!r}")
