"""Fault injection's shared pieces: seeded draws, fault windows and the record of a fault.

A fault is named by its scenario field (``faults.<name>``). Every draw is a
pure function of (scenario seed, fault name, index) -- the index is what the
fault acts on: a frame's number, a reading's tick, a request id, a servo tick
-- so an episode with faults is exactly repeatable, a fault never shifts the
random numbers of any other stage, and turning one fault on leaves the others'
draws unchanged.

A stage that injects faults records each as a ``FaultEvent`` in its context
and exposes them as ``fault_events(context) -> list[FaultEvent]``; the episode
collects them from every system of the diagram (``rtvla.diagrams.closed_loop``)
and names the faults active shortly before a failure (``faults_before``).
"""

import math
import zlib
from dataclasses import dataclass

import numpy as np

# How long before a failure a fault still counts as one of its causes (s):
# longer than the stack's slowest path from a fault to the arm (a stalled
# answer's chunk executes for about one execution horizon, ~0.5 s at 1x).
ATTRIBUTION_WINDOW = 2.0


@dataclass(frozen=True)
class FaultEvent:
    """One injected fault.

    Attributes:
        name: the fault's scenario field under ``faults`` (``camera_drop``, ...).
        t_start: when it began (s, simulation time).
        t_end: when it ended (s); ``t_start`` for an instantaneous one.
        detail: what happened, for a person ("frame 41 dropped").
    """

    name: str
    t_start: float
    t_end: float
    detail: str = ""


def fault_rng(seed: int, name: str, index: int) -> np.random.Generator:
    """The generator for fault ``name`` acting on item ``index`` of an episode with ``seed``."""
    # crc32 (not hash()) so that the stream does not change with PYTHONHASHSEED.
    return np.random.default_rng([int(seed), zlib.crc32(name.encode()), int(index)])


def fault_hits(seed: int, name: str, index: int, rate: float) -> bool:
    """Whether fault ``name`` strikes item ``index``: probability ``rate`` in [0, 1]."""
    return rate > 0.0 and fault_rng(seed, name, index).random() < rate


def fault_windows(seed: int, name: str, rate: float, duration: tuple[float, float], t_end: float) -> list[tuple]:
    """Windows ``(t_start, t_end)`` of a fault that starts at ``rate`` per second
    (a Poisson process) and lasts a uniform draw in ``duration`` (s), over
    ``[0, t_end]``. Windows do not overlap: the next one starts after the last one ends."""
    if rate <= 0.0 or not math.isfinite(t_end):
        return []
    rng = fault_rng(seed, name + ".windows", 0)  # its own stream, apart from per-item draws
    lo, hi = duration
    windows, t = [], 0.0
    while True:
        t += rng.exponential(1.0 / rate)
        if t >= t_end:
            return windows
        length = lo + (hi - lo) * rng.random()
        windows.append((t, t + length))
        t += length


def in_window(windows, t: float) -> bool:
    """Whether ``t`` is inside one of ``windows`` ``[(t_start, t_end), ...]`` (half open; e.g. ``fault_windows``'s)."""
    return any(start <= t < end for start, end in windows)


def faults_before(events: list[FaultEvent], t_fail: float, window: float = ATTRIBUTION_WINDOW) -> list[str]:
    """Names (sorted, once each) of the faults active within ``window`` seconds before ``t_fail``."""
    if not math.isfinite(t_fail):
        return []
    return sorted({e.name for e in events if e.t_start <= t_fail and e.t_end >= t_fail - window})


def fault_counts(events: list[FaultEvent]) -> dict[str, int]:
    """How many events of each fault, by name (sorted)."""
    counts: dict[str, int] = {}
    for e in events:
        counts[e.name] = counts.get(e.name, 0) + 1
    return dict(sorted(counts.items()))
