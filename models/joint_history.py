"""The joint reading aligned to a camera frame's true exposure (paper, section 3.2).

A frame stamped ``stamp`` was exposed at ``t_exp = stamp - t_camera``; if only
its arrival ``t_available`` is known, ``t_exp = t_available - t_readout -
t_camera``. A joint reading stamped ``s`` holds the position at ``s -
t_proprio``. So the position at the exposure is the reading *stamped*
``t_exp + t_proprio``, interpolated linearly between the two readings around
that stamp. Pairing each frame with it (instead of with the newest reading)
gives the policy an image and a joint state of the same instant.

``aligned_reading`` is the pure lookup on arrays of stamped readings;
``JointHistory`` is a small ring buffer of readings with the same lookup, for
a system that receives readings one at a time.

Lookups outside the buffered stamps: ``beyond="raise"`` (default) raises a
ValueError saying how far outside; ``"hold"`` returns the nearest reading;
``"extrapolate"`` extends the last (or first) segment linearly. A target
after the newest reading happens when ``t_proprio > t_camera + t_readout``
(the reading of the exposure instant has not arrived when the frame does).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from rtvla.models.arguments import whole_number

BEYOND = ("raise", "hold", "extrapolate")


def exposure_time(*, t_camera: float, frame_stamp: Optional[float] = None, t_available: Optional[float] = None,
                  t_readout: Optional[float] = None) -> float:
    """The frame's true exposure time, from its stamp or from its arrival."""
    if (frame_stamp is None) == (t_available is None):
        raise ValueError("exposure_time: give exactly one of frame_stamp and t_available")
    if frame_stamp is not None:
        return float(frame_stamp) - float(t_camera)
    if t_readout is None:
        raise ValueError("exposure_time: t_readout is needed to go back from the arrival time t_available")
    return float(t_available) - float(t_readout) - float(t_camera)


def interpolate_reading(stamps, q, t: float, beyond: str = "raise") -> np.ndarray:
    """The reading at stamp ``t``, linear between the stamped readings ``(stamps, q)``.

    Args:
        stamps: (m,) increasing stamps (s).
        q: (m, n) or (m,) readings.
        t: the stamp wanted (s).
        beyond: what to do outside ``[stamps[0], stamps[-1]]`` (module docstring).
    """
    if beyond not in BEYOND:
        raise ValueError(f"interpolate_reading: beyond must be one of {BEYOND}, got {beyond!r}")
    s = np.asarray(stamps, dtype=float)
    q = np.asarray(q, dtype=float)
    if s.ndim != 1 or s.size == 0:
        raise ValueError("interpolate_reading: no readings in the history")
    if q.shape[0] != s.size:
        raise ValueError(f"interpolate_reading: {s.size} stamps but {q.shape[0]} readings")
    if s.size > 1 and np.any(np.diff(s) <= 0):
        i = int(np.flatnonzero(np.diff(s) <= 0)[0]) + 1
        raise ValueError(f"interpolate_reading: stamps are not increasing at index {i} ({float(s[i])!r} after {float(s[i - 1])!r})")
    if not math.isfinite(t):
        raise ValueError(f"interpolate_reading: the wanted stamp must be finite, got {t!r}")
    if t < s[0] or t > s[-1]:
        if beyond == "raise":
            side = "before the oldest" if t < s[0] else "after the newest"
            ref = s[0] if t < s[0] else s[-1]
            raise ValueError(f"interpolate_reading: stamp {t:.6f} s is {abs(t - ref) * 1e3:.3f} ms {side} reading "
                             f"({ref:.6f} s); keep a longer history, or pass beyond='hold' or 'extrapolate'")
        if beyond == "hold" or s.size == 1:
            return q[0].copy() if t < s[0] else q[-1].copy()
        i = 0 if t < s[0] else s.size - 2
    else:
        i = int(np.clip(np.searchsorted(s, t, side="right") - 1, 0, max(s.size - 2, 0)))
        if s.size == 1:
            return q[0].copy()
    w = (t - s[i]) / (s[i + 1] - s[i])
    return (1 - w) * q[i] + w * q[i + 1]


def aligned_reading(stamps, q, *, t_camera: float, t_proprio: float, frame_stamp: Optional[float] = None,
                    t_available: Optional[float] = None, t_readout: Optional[float] = None,
                    beyond: str = "raise") -> np.ndarray:
    """The joint position at a frame's true exposure, from stamped readings.

    Args:
        stamps, q: the readings' stamps (s, increasing) and values ((m, n) or (m,)).
        t_camera, t_proprio: the delays (s).
        frame_stamp: the frame's stamp, or
        t_available and t_readout: its arrival time and the stamp-to-arrival delay.
        beyond: outside the buffered stamps (module docstring).
    """
    t_exp = exposure_time(t_camera=t_camera, frame_stamp=frame_stamp, t_available=t_available,
                          t_readout=t_readout)
    return interpolate_reading(stamps, q, t_exp + float(t_proprio), beyond)


class JointHistory:
    """A ring buffer of the last ``capacity`` stamped readings.

    Args:
        num_joints: n.
        capacity: readings kept; enough for ``t_camera + t_readout`` plus a few
            servo periods (e.g. 64 at 250 Hz covers 256 ms).
    """

    def __init__(self, num_joints: int, capacity: int = 64):
        whole_number(capacity, "JointHistory: capacity", 2)
        self.num_joints, self.capacity = int(num_joints), int(capacity)
        self._s = np.full(self.capacity, np.nan)
        self._q = np.zeros((self.capacity, self.num_joints))
        self._count = 0

    def __len__(self) -> int:
        return min(self._count, self.capacity)

    def push(self, stamp: float, q) -> None:
        """Add a reading; a reading with the newest stamp again is ignored (a
        sampler that saw the same reading twice), an older one is an error."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != self.num_joints:
            raise ValueError(f"JointHistory.push: expected {self.num_joints} joint values, got {q.size}")
        if self._count:
            last = self._s[(self._count - 1) % self.capacity]
            if stamp == last:
                return
            if stamp < last:
                raise ValueError(f"JointHistory.push: stamp {stamp!r} is older than the newest reading ({last!r})")
        i = self._count % self.capacity
        self._s[i], self._q[i] = stamp, q
        self._count += 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, q) in time order."""
        m = len(self)
        idx = (np.arange(self._count - m, self._count)) % self.capacity
        return self._s[idx].copy(), self._q[idx].copy()

    def at_stamp(self, t: float, beyond: str = "raise") -> np.ndarray:
        s, q = self.arrays()
        return interpolate_reading(s, q, t, beyond)

    def aligned(self, *, t_camera: float, t_proprio: float, frame_stamp: Optional[float] = None,
                t_available: Optional[float] = None, t_readout: Optional[float] = None,
                beyond: str = "raise") -> np.ndarray:
        """``aligned_reading`` on the buffered readings."""
        s, q = self.arrays()
        return aligned_reading(s, q, t_camera=t_camera, t_proprio=t_proprio, frame_stamp=frame_stamp,
                               t_available=t_available, t_readout=t_readout, beyond=beyond)
