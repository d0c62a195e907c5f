"""Checks of a chunk and its reference durations, shared by every method.

Bad input is a ``RetimingError`` naming the field and the first entry at
fault: a chunk with fewer than 2 waypoints, a NaN or inf anywhere, a
non-positive reference duration or speed factor, a reference of the wrong
length.
"""

from __future__ import annotations

import numpy as np

from rtvla.models.retiming.errors import RetimingError


def reference_durations(dt_demo: float, speed_factors) -> np.ndarray:
    """Per-step reference durations ``dt_demo / speed_factors`` (s), validated."""
    f = np.asarray(speed_factors, dtype=float)
    if f.ndim != 1 or f.size < 1:
        raise RetimingError(f"speed_factors must be a non-empty 1-D array, got shape {f.shape}")
    # The checks below run once per chunk: ``.all()`` on the test itself is a
    # few microseconds cheaper than ``np.any`` of its negation (a Python-level
    # wrapper); the entry at fault is looked for only when there is one.
    ok = np.isfinite(f) & (f > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise RetimingError(f"speed_factors[{i}] must be a finite number > 0, got {float(f[i])!r}")
    if not (np.isfinite(dt_demo) and dt_demo > 0):
        raise RetimingError(f"dt_demo must be a finite number > 0 s, got {dt_demo!r}")
    return dt_demo / f


def check_waypoints(waypoints) -> np.ndarray:
    """``waypoints`` as an (H, n) float array, H >= 2, every entry finite, or a
    ``RetimingError`` naming the first entry that is not."""
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] < 1:
        raise RetimingError(f"waypoints must be an (H, n) array with H >= 2 and n >= 1, got shape {w.shape}"
                            + (": a single waypoint has no step to time" if w.ndim == 2 and w.shape[0] == 1 else ""))
    if not np.isfinite(w).all():
        i, j = (int(x) for x in np.argwhere(~np.isfinite(w))[0])
        raise RetimingError(f"waypoints[{i}, {j}] is {float(w[i, j])!r}, not a finite position")
    return w


def check_chunk(waypoints, dt_ref) -> tuple[np.ndarray, np.ndarray]:
    """``(waypoints (H, n), dt_ref (H-1,))`` as float arrays, or a ``RetimingError``
    naming the first entry that cannot be used."""
    w = check_waypoints(waypoints)
    dt = np.asarray(dt_ref, dtype=float)
    if dt.shape != (w.shape[0] - 1,):
        raise RetimingError(f"dt_ref (speed_factors) must have H-1 = {w.shape[0] - 1} entries, got shape {dt.shape}")
    ok = np.isfinite(dt) & (dt > 0)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise RetimingError(f"dt_ref[{i}] is {float(dt[i])!r}, not a finite duration > 0 s")
    return w, dt

