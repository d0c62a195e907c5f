"""MPC back-end failures as a fault (``faults.mpc_failure``): which servo ticks
lose their solve, and how.

``ERROR``: the back-end call raises (a solver error): no answer at all.
``TIMEOUT``: the solve runs but its answer arrives after the tick's deadline,
so the tick cannot use it -- the same outcome as ``MpcController``'s
``time_budget``, drawn instead of measured so that the episode stays
repeatable. Either way the controller falls back (``CODE_FALLBACK_FAILED``).
"""

from __future__ import annotations

from rtvla.models.faults import fault_rng

NAME = "mpc_failure"
ERROR, TIMEOUT, MIXED = "error", "timeout", "mixed"
KINDS = (ERROR, TIMEOUT, MIXED)


def tick_failure(seed: int, tick: int, rate: float, kind: str) -> str:
    """How the back-end fails on servo tick ``tick`` ("" if it does not):
    probability ``rate`` per tick; ``kind`` ``error``, ``timeout`` or
    ``mixed`` (each failure one or the other with probability 1/2, from the
    same per-tick stream). The first draw is ``fault_hits``'s, so the ticks hit
    do not depend on ``kind``."""
    if rate <= 0.0:
        return ""
    rng = fault_rng(seed, NAME, tick)
    if rng.random() >= rate:
        return ""
    if kind == MIXED:
        return TIMEOUT if rng.random() < 0.5 else ERROR
    return kind
