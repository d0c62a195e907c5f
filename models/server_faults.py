"""The policy server's faults, as pure functions of (seed, request id, time).

- ``inference_stall``: a request's inference takes ``stall_duration`` longer
  (a uniform draw in the fault's ``duration``) with probability ``rate``.
- ``server_silence``: windows (``rtvla.models.faults.fault_windows``) in which
  the server answers nothing: a request seen in one is lost, and an
  inference still running when one starts is lost with it (a restart).
- ``malformed_chunk``: with probability ``rate`` an answer is garbage of one
  of the fault's ``kinds`` (drawn uniformly): ``nan`` (a waypoint is NaN),
  ``shape`` (half the waypoints are missing), ``limits`` (the second half of
  the chunk leaves the joint range by ``LIMIT_EXCURSION``), ``time`` (the
  chunk says it starts ``TIME_BACKWARDS`` before it was requested).

Each draw is seeded by the fault's name (``rtvla.models.faults``), so turning
one on changes no other random number of the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rtvla.models.faults import fault_hits, fault_rng

MALFORMED_KINDS = ("nan", "shape", "limits", "time")
# How far a ``limits`` chunk leaves the range (rad): well beyond what the
# executor clips silently (``rtvla.models.chunk_plan.LIMIT_TOLERANCE``).
LIMIT_EXCURSION = 0.5
# How far before its request a ``time`` chunk says it starts (s).
TIME_BACKWARDS = 0.5


def stall_duration(seed: int, request_id: int, rate: float, duration) -> float:
    """Extra seconds of inference for ``request_id`` (0 when it does not stall)."""
    if not fault_hits(seed, "inference_stall", request_id, rate):
        return 0.0
    lo, hi = duration
    return float(lo + (hi - lo) * fault_rng(seed, "inference_stall.duration", request_id).random())


def malformed_kind(seed: int, request_id: int, rate: float, kinds) -> str:
    """The kind of garbage the answer to ``request_id`` is, or "" for a good one."""
    if not kinds or not fault_hits(seed, "malformed_chunk", request_id, rate):
        return ""
    return str(kinds[int(fault_rng(seed, "malformed_chunk.kind", request_id).integers(len(kinds)))])


def corrupt_waypoints(waypoints: np.ndarray, kind: str, upper) -> np.ndarray:
    """``waypoints`` (H, n) made garbage of ``kind`` (``shape`` and ``time``
    are applied where the chunk is published, the buffer having a fixed
    shape): a copy."""
    w = np.array(waypoints, dtype=float)
    if kind == "nan":
        w[w.shape[0] // 2, 0] = math.nan
    elif kind == "limits":
        w[w.shape[0] // 2:, 0] = np.asarray(upper, dtype=float)[0] + LIMIT_EXCURSION
    return w


@dataclass(frozen=True)
class ServerFaults:
    """The server's faults of one episode (none by default).

    Attributes:
        stall_rate, stall_duration: ``faults.inference_stall``'s rate and [lo, hi] (s).
        silence: the ``faults.server_silence`` windows ``[(start, end), ...]`` (s), sorted.
        malformed_rate, malformed_kinds: ``faults.malformed_chunk``'s.
        upper: the joint range's upper bounds (rad), for ``limits`` garbage.
    """

    stall_rate: float = 0.0
    stall_duration: tuple = (0.5, 2.0)
    silence: tuple = ()
    malformed_rate: float = 0.0
    malformed_kinds: tuple = MALFORMED_KINDS
    upper: tuple = ()

    @property
    def active(self) -> bool:
        """Whether any per-request fault is on (silence is checked every tick)."""
        return self.stall_rate > 0 or self.malformed_rate > 0

    def stall(self, seed: int, request_id: int) -> float:
        return stall_duration(seed, request_id, self.stall_rate, self.stall_duration)

    def malformed(self, seed: int, request_id: int) -> str:
        return malformed_kind(seed, request_id, self.malformed_rate, self.malformed_kinds)

    def corrupt(self, waypoints, kind: str) -> np.ndarray:
        return corrupt_waypoints(waypoints, kind, self.upper)

    @staticmethod
    def backwards(t_request: float) -> float:
        """A ``time`` chunk's start: before its request was made."""
        return t_request - TIME_BACKWARDS
