"""Retiming: new step durations for a chunk's waypoints; the path is untouched.

Every method returns a ``Retiming``: the (H-1,) step durations. Only time
changes -- the waypoints a VLA gives stay exactly where they are (paper,
section 4.1), so real-time chunking's prefix matching is unaffected.

``uniform_squeeze`` is the baseline: each step lasts its reference duration
``dt_demo / speed_factor``. The paper's QP (and the others of issue 4) plug in
beside it with the same signature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Retiming:
    """Result of a retiming method.

    Attributes:
        step_durations: (H-1,) seconds between consecutive waypoints.
        method: the method's name.
    """

    step_durations: np.ndarray
    method: str


def reference_durations(dt_demo: float, speed_factors) -> np.ndarray:
    """Per-step reference durations ``dt_demo / speed_factors`` (s), validated."""
    f = np.asarray(speed_factors, dtype=float)
    if f.ndim != 1 or f.size < 1:
        raise ValueError(f"speed_factors must be a non-empty 1-D array, got shape {f.shape}")
    bad = ~(np.isfinite(f) & (f > 0))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"speed_factors[{i}] must be a finite number > 0, got {f[i]!r}")
    if not (np.isfinite(dt_demo) and dt_demo > 0):
        raise ValueError(f"dt_demo must be a finite number > 0 s, got {dt_demo!r}")
    return dt_demo / f


def uniform_squeeze(waypoints, dt_demo: float, speed_factors) -> Retiming:
    """The baseline: step i lasts ``dt_demo / speed_factors[i]``.

    Args:
        waypoints: (H, n) joint positions; only its shape is used.
        dt_demo: demonstration step (s).
        speed_factors: (H-1,) per-step speed-up factors (> 0).
    """
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[0] < 2:
        raise ValueError(f"waypoints must be an (H, n) array with H >= 2, got shape {w.shape}")
    dt = reference_durations(dt_demo, speed_factors)
    if dt.size != w.shape[0] - 1:
        raise ValueError(f"speed_factors must have H-1 = {w.shape[0] - 1} entries, got {dt.size}")
    return Retiming(step_durations=dt, method="uniform")


METHODS = {"uniform": uniform_squeeze}
